"""The episode as an environment with Gymnasium's API (reset, step), without needing Gymnasium.

    env = Env(models=Models.load("out/models/baseline"))
    obs, info = env.reset(options={"split": "test", "index": 17})
    obs, reward, terminated, truncated, info = env.step(env.models.predict(obs["board"], obs["instruction"]))

An action is a Plan (from Models.predict / advise) or a dict {"source": xyz, "target": xyz}
(metres; optional "grasp": where to grasp when not at the source point); None asks the Env's own
models. The move runs in the physics simulation; the reward is minus the placement error (block
lengths, where the block came to rest vs the gold target); info is the move's record, the fields
of `blocks episode`'s episode.json: info["physics"]["success"] (the gold block moved and at rest
within 1 block length of the gold target) and info["physics"]["right_block"] (the gold block grasped). whole_task=True carries the board over a corpus task's ten
moves (options {"index": task}); each step's observation is the board as the physics left it.
"""

import json as _json

import numpy as _np

from . import _core


class Env:
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, data_dir=None, models=None, images=False, whole_task=False, split="test",
                 instruction_set=0, view="top", image_size=256, corpus=None):
        from . import Corpus  # the package's, not a copy

        self.corpus = corpus or Corpus(data_dir)
        self.models = models
        self.images = bool(images)
        self.whole_task = bool(whole_task)
        from . import MAX_IMAGE_SIDE

        if isinstance(image_size, bool) or not isinstance(image_size, (int, _np.integer)) or not 1 <= image_size <= MAX_IMAGE_SIDE:
            raise ValueError(f"image_size {image_size!r}: a whole number of pixels, 1..{MAX_IMAGE_SIDE}")
        if isinstance(instruction_set, bool) or not isinstance(instruction_set, (int, _np.integer)):
            raise ValueError(f"instruction_set {instruction_set!r}: a whole number, 0..8")
        self._view, self._image_size, self._instruction_set = str(view), int(image_size), int(instruction_set)
        self._split_name = None
        self._core = None
        self._rng = _np.random.default_rng()
        self._obs = None
        self._terminated = False
        self._use_split(split)

    def _use_split(self, name):
        if name == self._split_name:
            return
        self._core = _core.Environment(self.corpus.split(name), self.whole_task, self._instruction_set, self.images,
                                       self._view, self._image_size)
        self._split_name = name

    @property
    def split(self):
        return self._split_name

    def _observation(self, d):
        obs = {"board": d["board"], "instruction": d["instruction"]}
        if self.images:
            obs["image"] = d["image"]
        self._obs = obs
        return obs

    def _open(self):
        if self._core is None:
            raise RuntimeError("the environment is closed")
        return self._core

    def reset(self, seed=None, options=None):
        """options: {"split": "dev"|"test"|"train", "index": i} (an instruction; with whole_task a
        task); without an index, one is drawn (seeded by `seed`)."""
        options = dict(options or {})
        unknown = set(options) - {"split", "index"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: split, index")
        if seed is not None:
            self._rng = _np.random.default_rng(seed)
        self._use_split(options.get("split", self._split_name))
        index = options.get("index")
        if index is None:
            split = self.corpus.split(self._split_name)
            index = int(self._rng.integers(split.num_tasks if self.whole_task else len(split)))
        if isinstance(index, bool) or not isinstance(index, (int, _np.integer)):
            raise ValueError(f"index {index!r}: a whole number")
        if not -2**31 <= index < 2**31:  # the C++ side's range; the split's own bounds are checked there
            split = self.corpus.split(self._split_name)
            n = split.num_tasks if self.whole_task else len(split)
            raise ValueError(f"index {index} outside the {self._split_name} split (0..{n - 1})")
        d = self._open().reset(int(index))
        self._terminated = False
        info = {"split": self._split_name, "index": self._core.current()["index"]}
        return self._observation(d), info

    def gold(self):
        """The current move's gold on the board as it is now: index (in the split), task, move,
        source, target (metres), moved_block. For scoring and oracles; a model must not read it."""
        return self._open().current()

    def plan(self, observation):
        """The Env's models' plan for an observation."""
        if self.models is None:
            raise ValueError("this Env has no models: pass models=Models.load(DIR), or give the action")
        return self.models.predict(observation["board"], observation["instruction"])

    def step(self, action):
        if action is None:
            if self._obs is None:
                raise RuntimeError("step before reset: call reset() first")
            if self._terminated:
                raise RuntimeError("the episode is over: call reset() to start another")
            action = self.plan(self._obs)
        if isinstance(action, dict):
            unknown = set(action) - {"source", "target", "grasp"}
            if unknown or not {"source", "target"} <= set(action):
                raise ValueError(f"an action is {{'source': xyz, 'target': xyz[, 'grasp': xyz]}}, not keys {sorted(action)}")
            action = _core.point_plan(_np.asarray(action["source"], dtype=float), _np.asarray(action["target"], dtype=float),
                                      None if action.get("grasp") is None else _np.asarray(action["grasp"], dtype=float))
        elif not isinstance(action, _core.Plan):
            raise ValueError(f"an action is a Plan or a dict with source and target, not {type(action).__name__}")
        d = self._open().step(action)
        self._terminated = bool(d["terminated"])
        info = _json.loads(d["record"])
        if self.whole_task:
            info["drift"] = d["drift"]
        return self._observation(d), float(d["reward"]), bool(d["terminated"]), False, info

    def render(self):
        """The last observation's image (images=True)."""
        return None if self._obs is None else self._obs.get("image")

    def close(self):
        self._core = None
