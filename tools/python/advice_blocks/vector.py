"""Several environments stepped at once, with Gymnasium's vector API.

    envs = VectorEnv(2, corpus=corpus, split="dev")
    obs, infos = envs.reset(seed=1)                 # obs["board"]: (2, 20, 3); obs["instruction"]: 2 str
    obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

Each environment is an Env (its own simulator and renderer) stepped on its own thread; the C++
side releases the GIL while it predicts, simulates and draws, so 2 environments on 2 cores take
about the time of one. reset(seed=s) seeds environment i with s + i, so environment i gives the
same records as Env(...).reset(seed=s + i). Autoreset as Gymnasium's default ("next step"): the
step after an environment's episode ends resets it (its action ignored, reward 0).
"""

import concurrent.futures as _futures
import os as _os

import numpy as _np

from .env import Env, _gym, _spaces

MAX_ENVS = 256

try:
    _VectorBase = _gym.vector.VectorEnv if _gym is not None and isinstance(getattr(getattr(_gym, "vector", None), "VectorEnv", None), type) else object
    _batch_space = _gym.vector.utils.batch_space if _VectorBase is not object else None
    _NEXT_STEP = getattr(getattr(_gym.vector, "AutoresetMode", None), "NEXT_STEP", "NextStep") if _VectorBase is not object else "NextStep"
except AttributeError:
    _VectorBase, _batch_space, _NEXT_STEP = object, None, "NextStep"
if _batch_space is None:
    _batch_space = _spaces.batch_space


def _vector_infos(infos):
    """Gymnasium's vector form of per-environment info dicts: each key an array over the
    environments, with "_key" saying which environments have it."""
    n = len(infos)
    out = {}
    for i, info in enumerate(infos):
        for k, v in info.items():
            if k not in out:
                out[k] = _np.empty(n, dtype=object)
                out["_" + k] = _np.zeros(n, dtype=bool)
            out[k][i] = v
            out["_" + k][i] = True
    return out


class VectorEnv(_VectorBase):
    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": _NEXT_STEP}

    def __init__(self, num_envs, threads=None, **env_kwargs):
        """num_envs Env(**env_kwargs), sharing one Corpus; threads: how many step at once (default:
        num_envs, at most the machine's cores)."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, _np.integer)) or not 1 <= num_envs <= MAX_ENVS:
            raise ValueError(f"num_envs {num_envs!r}: a whole number, 1..{MAX_ENVS}")
        if threads is None:
            threads = min(int(num_envs), _os.cpu_count() or 1)
        if isinstance(threads, bool) or not isinstance(threads, (int, _np.integer)) or not 1 <= threads <= num_envs:
            raise ValueError(f"threads {threads!r}: a whole number, 1..num_envs ({num_envs})")
        if "corpus" not in env_kwargs or env_kwargs["corpus"] is None:
            from . import Corpus

            env_kwargs["corpus"] = Corpus(env_kwargs.pop("data_dir", None))
        self.num_envs = int(num_envs)
        self.envs = [Env(**env_kwargs) for _ in range(self.num_envs)]
        self.render_mode = self.envs[0].render_mode
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = _batch_space(self.single_observation_space, self.num_envs)
        self.action_space = _batch_space(self.single_action_space, self.num_envs)
        self._pool = _futures.ThreadPoolExecutor(max_workers=int(threads), thread_name_prefix="advice_blocks_env")
        self._autoreset = _np.zeros(self.num_envs, dtype=bool)
        self.closed = False

    def _map(self, fn, items):
        return list(self._pool.map(fn, items))

    def _batch(self, observations):
        out = {}
        for k in observations[0]:
            values = [o[k] for o in observations]
            out[k] = tuple(values) if isinstance(values[0], str) else _np.stack(values)
        return out

    def _open(self):
        if self.closed:
            raise RuntimeError("the vector environment is closed")

    def reset(self, *, seed=None, options=None):
        """seed: environment i is seeded seed + i (None: unseeded); options as Env.reset's, for
        every environment."""
        self._open()
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, _np.integer)) or seed < 0):
            raise ValueError(f"seed {seed!r}: a whole number, 0 or more")
        seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        results = self._map(lambda i: self.envs[i].reset(seed=seeds[i], options=options), range(self.num_envs))
        self._autoreset[:] = False
        return self._batch([r[0] for r in results]), _vector_infos([r[1] for r in results])

    def _actions(self, actions):
        """Per-environment actions from a batch (a dict of arrays with a leading num_envs axis, as
        action_space.sample() gives) or a sequence of num_envs actions (Plans, dicts or None)."""
        if isinstance(actions, dict):
            for k, v in actions.items():
                if _np.shape(v)[:1] != (self.num_envs,):
                    raise ValueError(f"actions[{k!r}] has shape {_np.shape(v)}: its first axis must be num_envs ({self.num_envs})")
            return [{k: _np.asarray(v)[i] for k, v in actions.items()} for i in range(self.num_envs)]
        if isinstance(actions, (list, tuple)) and len(actions) == self.num_envs:
            return list(actions)
        raise ValueError(f"actions: a dict of arrays with a first axis of {self.num_envs}, or {self.num_envs} actions, "
                         f"not {type(actions).__name__}")

    def step(self, actions):
        self._open()
        per_env = self._actions(actions)

        def one(i):
            env = self.envs[i]
            if self._autoreset[i]:
                obs, info = env.reset()
                return obs, 0.0, False, False, info
            return env.step(per_env[i])

        # Every action is checked before any environment moves (a bad one changes nothing).
        from .env import _action_point

        for i, a in enumerate(per_env):
            if isinstance(a, dict) and not self._autoreset[i]:
                for k in ("source", "target"):
                    if k in a:
                        _action_point(a[k], f"{k} of environment {i}")
        results = self._map(one, range(self.num_envs))
        rewards = _np.array([r[1] for r in results], dtype=_np.float64)
        terminations = _np.array([r[2] for r in results], dtype=bool)
        truncations = _np.array([r[3] for r in results], dtype=bool)
        self._autoreset = terminations | truncations
        return self._batch([r[0] for r in results]), rewards, terminations, truncations, _vector_infos([r[4] for r in results])

    def render(self):
        """Each environment's frame (render_mode "rgb_array"), a tuple."""
        self._open()
        return tuple(e.render() for e in self.envs)

    def close(self):
        if not self.closed:
            self._pool.shutdown(wait=True)
            for e in self.envs:
                e.close()
            self.closed = True

    def __del__(self):
        try:
            self.close()
        except Exception:  # (interpreter shutdown)
            pass
