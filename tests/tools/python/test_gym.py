"""The environment as Gymnasium defines it: a conformance check that does what Gymnasium's
environment checker does (every reset and step output inside its space, dtypes and shapes,
determinism under a seed, render per mode, close), run without Gymnasium, and Gymnasium's own
checker wherever Gymnasium is importable; gymnasium.make through a faithful stand-in; the vector
environment against separate environments; bad input from Python."""

import os
import subprocess
import sys

import numpy as np
import pytest

import advice_blocks as ab
from conftest import DATA


@pytest.fixture(scope="module")
def corpus():
    return ab.Corpus(DATA)


def _same(a, b):
    if isinstance(a, dict):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return a == b


def check_env(env, steps=3, seed=7):
    """What gymnasium.utils.env_checker.check_env checks, for this environment: raises
    AssertionError naming what is wrong."""
    assert hasattr(env, "observation_space") and hasattr(env, "action_space"), "no spaces"
    assert "render_fps" in env.metadata and env.metadata["render_modes"] == ["rgb_array"], env.metadata
    obs, info = env.reset(seed=seed)
    assert isinstance(info, dict), "reset's info is not a dict"
    for k, space in env.observation_space.spaces.items():
        assert k in obs, f"reset's observation has no {k!r}"
        if hasattr(space, "dtype") and isinstance(obs[k], np.ndarray):
            assert obs[k].dtype == space.dtype, f"{k}: dtype {obs[k].dtype}, the space's {space.dtype}"
            assert obs[k].shape == space.shape, f"{k}: shape {obs[k].shape}, the space's {space.shape}"
        assert space.contains(obs[k]), f"reset's {k!r} is outside its space"
    assert env.observation_space.contains(obs), "reset's observation is outside the observation space"
    # Determinism: the same seed gives the same observation, and the same draws of np_random.
    obs_again, _ = env.reset(seed=seed)
    assert _same(obs, obs_again), "reset(seed) is not deterministic"
    env.action_space.seed(seed)
    for _ in range(steps):
        action = env.action_space.sample()
        assert env.action_space.contains(action), "action_space.sample() is outside action_space"
        obs, reward, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs), "step's observation is outside the observation space"
        assert isinstance(reward, float) and np.isfinite(reward), f"reward {reward!r}"
        assert isinstance(terminated, bool) and isinstance(truncated, bool), "terminated / truncated are not bools"
        assert isinstance(info, dict), "step's info is not a dict"
        if terminated or truncated:
            obs, _ = env.reset()
    if env.render_mode == "rgb_array":
        frame = env.render()
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3, \
            "render() in rgb_array mode is not an (H, W, 3) uint8 frame"
    else:
        assert env.render() is None
    env.close()


@pytest.mark.parametrize("kwargs", [{}, {"images": True, "image_size": 64}, {"render_mode": "rgb_array", "image_size": 48},
                                    {"whole_task": True}])
def test_the_environment_conforms_to_gymnasium(corpus, kwargs):
    check_env(ab.Env(corpus=corpus, split="dev", **kwargs))


def test_the_conformance_check_fails_when_a_board_leaves_its_space(corpus):
    env = ab.Env(corpus=corpus, split="dev")
    original = env._observation

    def bad(d):
        obs = original(d)
        obs["board"] = obs["board"][:5]  # a board of another shape
        return obs

    env._observation = bad
    with pytest.raises(AssertionError, match="board"):
        check_env(env)
    env = ab.Env(corpus=corpus, split="dev")
    env._observation = lambda d: dict(original(d), mask=np.full(20, 2, dtype=np.int8))
    with pytest.raises(AssertionError, match="mask"):
        check_env(env)


def test_the_real_checker_where_gymnasium_is_importable(corpus):
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env

    env = ab.Env(corpus=corpus, split="dev", render_mode="rgb_array", image_size=48)
    assert isinstance(env, gymnasium.Env)
    gymnasium_check_env(env, skip_render_check=False)
    made = gymnasium.make("AdviceBlocks-v0", corpus=corpus, split="dev")
    obs, _ = made.reset(seed=1)
    assert made.observation_space.contains(obs)


def test_gymnasium_make_through_a_faithful_stand_in(tmp_path):
    """Debian 12 has no Gymnasium: a stand-in with its registry, register, make (entry point and
    keyword arguments, as Gymnasium 1.x resolves them) and Env base class."""
    (tmp_path / "gymnasium.py").write_text(
        "import importlib\n"
        "registry = {}\n"
        "class Env:\n"
        "    pass\n"
        "class EnvSpec:\n"
        "    def __init__(self, id, entry_point, kwargs):\n"
        "        self.id, self.entry_point, self.kwargs = id, entry_point, kwargs\n"
        "def register(id, entry_point, **kwargs):\n"
        "    if id in registry: raise ValueError('registered twice: ' + id)\n"
        "    registry[id] = EnvSpec(id, entry_point, kwargs.get('kwargs', {}))\n"
        "def make(id, **kwargs):\n"
        "    spec = registry[id]\n"
        "    module, name = spec.entry_point.split(':')\n"
        "    env = getattr(importlib.import_module(module), name)(**dict(spec.kwargs, **kwargs))\n"
        "    if not isinstance(env, Env): raise TypeError('not a gymnasium.Env')\n"
        "    env.spec = spec\n"
        "    return env\n")
    code = ("import gymnasium, advice_blocks\n"
            "env = gymnasium.make('AdviceBlocks-v0', split='dev')\n"
            "assert isinstance(env, advice_blocks.Env) and isinstance(env, gymnasium.Env)\n"
            "obs, info = env.reset(seed=2)\n"
            "assert env.observation_space.contains(obs)\n"
            "obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
            "assert env.observation_space.contains(obs) and term\n"
            "import importlib; importlib.reload(advice_blocks)  # registering again is harmless\n"
            "print(env.spec.id)\n")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ['PYTHONPATH']}", BLOCKS_DATA=DATA)
    r = subprocess.run([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert r.returncode == 0, r.stdout
    assert r.stdout.strip().endswith("AdviceBlocks-v0")


def test_the_vector_environment_gives_each_environment_the_records_of_a_separate_one(corpus):
    envs = ab.VectorEnv(2, corpus=corpus, split="dev")
    obs, infos = envs.reset(seed=11)
    assert obs["board"].shape == (2, 20, 3) and obs["mask"].shape == (2, 20) and len(obs["instruction"]) == 2
    assert envs.observation_space.contains(obs)
    envs.action_space.seed(5)
    actions = envs.action_space.sample()
    obs2, rewards, terminations, truncations, infos = envs.step(actions)
    assert rewards.shape == (2,) and rewards.dtype == np.float64 and terminations.all() and not truncations.any()
    for i in range(2):
        one = ab.Env(corpus=corpus, split="dev")
        o, info = one.reset(seed=11 + i)
        assert _same(o, {k: (v[i] if isinstance(v, np.ndarray) else v[i]) for k, v in obs.items()})
        o2, reward, *_, record = one.step({k: v[i] for k, v in actions.items()})
        assert reward == rewards[i]
        assert o2["board"].tolist() == obs2["board"][i].tolist()
        # (Gymnasium's vector infos: each of the record's keys an array over the environments.)
        theirs = {k: v[i] for k, v in infos.items() if not k.startswith("_") and infos["_" + k][i]}
        for r in (theirs, record):
            r["physics"] = {k: v for k, v in r["physics"].items() if k != "wall_seconds"}
        assert theirs == record
    # Autoreset (Gymnasium's "next step"): the step after the episodes end resets them.
    obs3, rewards3, terminations3, _, _ = envs.step(envs.action_space.sample())
    assert (rewards3 == 0).all() and not terminations3.any()
    envs.close()
    with pytest.raises(RuntimeError, match="closed"):
        envs.reset()


def test_bad_input_from_python_is_a_value_error_and_changes_nothing(corpus):
    env = ab.Env(corpus=corpus, split="dev")
    obs, info = env.reset(seed=4)
    before = env.gold()
    for action, message in [({"source": [float("nan"), 0.08, 0], "target": [0, 0.08, 0]}, "not finite"),
                            ({"source": [5, 0.08, 0], "target": [0, 0.08, 0]}, "outside the action space"),
                            ({"source": [0, 0.08], "target": [0, 0.08, 0]}, "3 numbers"),
                            ({"source": "here", "target": [0, 0.08, 0]}, "3 numbers"),
                            ({"source": [0, 0.08, 0], "target": [0, -1, 0]}, "outside the action space")]:
        with pytest.raises(ValueError, match=message):
            env.step(action)
    assert _same(env.gold(), before)  # nothing moved
    for options, message in [({"index": 0, "colour": "red"}, "unknown reset option"), ("index", "a dict"),
                             ({"split": "holdout"}, "one of train, dev, test")]:
        with pytest.raises(ValueError, match=message):
            env.reset(options=options)
    with pytest.raises(ValueError, match="seed -1"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="render_mode 'human'"):
        ab.Env(corpus=corpus, render_mode="human")
    for n in (0, -1, 10**6, 2.0, True):
        with pytest.raises(ValueError, match="num_envs"):
            ab.VectorEnv(n, corpus=corpus)
    envs = ab.VectorEnv(2, corpus=corpus, split="dev")
    envs.reset(seed=1)
    with pytest.raises(ValueError, match="first axis"):
        envs.step({"source": np.zeros((3, 3)), "target": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="environment 1"):
        envs.step({"source": np.array([[0, 0.08, 0], [9, 0.08, 0]]), "target": np.array([[0, 0.08, 0], [0, 0.08, 0]])})
    envs.close()


def test_the_package_has_a_version():
    assert ab.__version__.count(".") == 2


def test_a_missing_corpus_is_named_in_python_words(tmp_path):
    with pytest.raises(RuntimeError, match=r"data_dir .*: no trainset_blank.json.gz there"):
        ab.Corpus(tmp_path)
    code = "import advice_blocks as ab\ntry:\n    ab.Corpus()\nexcept RuntimeError as e:\n    print(e)\n"
    env = {k: v for k, v in os.environ.items() if k != "BLOCKS_DATA"}
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert "Pass Corpus(data_dir=DIR)" in r.stdout and "--data" not in r.stdout, r.stdout


def test_a_vector_environment_with_images_draws_what_separate_environments_draw(corpus):
    """Each environment's renderer is used by whichever thread of the pool steps it."""
    envs = ab.VectorEnv(2, corpus=corpus, split="dev", images=True, image_size=64)
    obs, _ = envs.reset(seed=21)
    for _ in range(6):  # moves and autoresets, on either thread
        obs, *_ = envs.step(envs.action_space.sample())
    assert obs["image"].shape == (2, 64, 64, 3) and obs["image"].dtype == np.uint8
    envs.close()
    one = ab.Env(corpus=corpus, split="dev", images=True, image_size=64)
    o, _ = one.reset(seed=21)
    again = ab.VectorEnv(2, corpus=corpus, split="dev", images=True, image_size=64)
    first, _ = again.reset(seed=21)
    assert np.array_equal(first["image"][0], o["image"])
    again.close()
