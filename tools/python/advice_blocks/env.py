"""The episode as a Gymnasium environment.

    env = Env(models=Models.load("out/models/baseline"))          # or gymnasium.make("AdviceBlocks-v0", ...)
    obs, info = env.reset(seed=1, options={"split": "test", "index": 17})
    obs, reward, terminated, truncated, info = env.step(env.models.predict(obs))

Where Gymnasium is importable, Env is a gymnasium.Env and its spaces are gymnasium.spaces; where it
is not, the same class with the same attributes and this package's spaces (advice_blocks.spaces).

observation_space, a Dict:
  "board"        Box(-inf, inf, (20, 3), float64): block centres in metres, one row per block slot
                 (x right, y up, z towards the board's top); rows past the board's blocks are 0
  "mask"         Box(0, 1, (20,), int8): 1 for the rows that hold a block
  "instruction"  Text(0..2000 characters): the move's instruction ("" once a whole task is over)
  "image"        Box(0, 255, (S, S, 3), uint8), with images=True: the board drawn (view, image_size)
action_space, a Dict of "source" and "target", each a Box of 3 metres in the table's box
  (|x|, |z| <= 1, 0.06 <= y <= 3.1). step also takes a Plan (from Models.predict / advise), the
  action dict with an optional "grasp" point (where to grasp when not at the source point), or None
  (the Env's own models).
The move runs in the physics simulation; the reward is minus the placement error (block lengths,
where the block came to rest vs the gold target); info is the move's record, the fields of `blocks
episode`'s episode.json: info["physics"]["success"] (the gold block moved and at rest within 1 block
length of the gold target) and info["physics"]["right_block"] (the gold block grasped). whole_task=True
carries the board over a corpus task's ten moves (options {"index": task}); each step's observation
is the board as the physics left it. render_mode "rgb_array": render() returns the board drawn.
"""

import json as _json

import numpy as _np

from . import _core


try:  # Gymnasium where it is installed; the same attributes without it
    import gymnasium as _gym

    _Base = _gym.Env if isinstance(getattr(_gym, "Env", None), type) else object
    _spaces = _gym.spaces if hasattr(getattr(_gym, "spaces", None), "Box") else None
except ImportError:
    _gym, _Base, _spaces = None, object, None
if _spaces is None:
    from . import spaces as _spaces

MAX_BLOCKS = 20                       # board rows (learn::kMaxBlocks)
MAX_ABS_XZ, MIN_HEIGHT, MAX_HEIGHT = 1.0, 0.06, 3.1  # m: the table's box (learn::kMaxAbsXZ, ...)
MAX_INSTRUCTION_CHARS = 2000          # as the program takes
# Every character of the corpus's instructions (printable ASCII, tab and newline, Latin-1 and
# Unicode punctuation such as "’" and the zero-width space some annotators typed).
INSTRUCTION_CHARSET = frozenset([chr(c) for c in (9, 10, 13)] + [chr(c) for c in range(32, 127)] +
                                [chr(c) for c in range(0xA0, 0x100)] + [chr(c) for c in range(0x2000, 0x2070)])


def point_box():
    low = _np.array([-MAX_ABS_XZ, MIN_HEIGHT, -MAX_ABS_XZ])
    high = _np.array([MAX_ABS_XZ, MAX_HEIGHT, MAX_ABS_XZ])
    return _spaces.Box(low, high, dtype=_np.float64)


class Env(_Base):
    """One move of the corpus (or, with whole_task=True, a task's ten moves) executed in physics.

    Env(data_dir=None, models=None, images=False, whole_task=False, split="test", instruction_set=0,
        view="top", image_size=256, corpus=None, render_mode=None)

    observation_space, a Dict: "board" Box(-inf, inf, (20, 3), float64), block centres in metres
    (rows past the board's blocks are 0); "mask" Box(0, 1, (20,), int8), 1 for the rows that hold a
    block; "instruction" Text(0..2000); "image" Box(0, 255, (image_size, image_size, 3), uint8)
    with images=True.
    action_space, a Dict: "source" and "target", each Box of 3 metres in the table's box
    (|x|, |z| <= 1, 0.06 <= y <= 3.1). step() also takes a Plan (Models.predict(obs)), the dict
    with an optional "grasp" point, or None (the Env's own models).
    reward: minus the placement error in block lengths; info: the move's record (episode.json).
    reset(seed=, options={"split": ..., "index": ...}); render() with render_mode="rgb_array".
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, data_dir=None, models=None, images=False, whole_task=False, split="test",
                 instruction_set=0, view="top", image_size=256, corpus=None, render_mode=None):
        from . import Corpus  # the package's, not a copy

        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: None or 'rgb_array'")
        self.render_mode = render_mode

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
        self._np_random = None
        self._obs = None
        self._board = None  # the board now, (n, 3)
        self._terminated = False
        self._use_split(split)
        spaces = {"board": _spaces.Box(-_np.inf, _np.inf, (MAX_BLOCKS, 3), _np.float64),
                  "mask": _spaces.Box(0, 1, (MAX_BLOCKS,), _np.int8),
                  "instruction": _spaces.Text(MAX_INSTRUCTION_CHARS, min_length=0, charset=INSTRUCTION_CHARSET)}
        if self.images:
            spaces["image"] = _spaces.Box(0, 255, (self._image_size, self._image_size, 3), _np.uint8)
        self.observation_space = _spaces.Dict(spaces)
        self.action_space = _spaces.Dict({"source": point_box(), "target": point_box()})

    _np_random_seed = None  # the seed of the last reset(seed=)

    if _Base is object:  # what gymnasium.Env gives its subclasses
        spec = None

        @property
        def np_random_seed(self):
            return self._np_random_seed

        @property
        def unwrapped(self):
            return self

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.close()
            return False

    @property
    def np_random(self):
        """The generator that draws boards when reset() is given no index (seeded by reset(seed=))."""
        if self._np_random is None:
            self._np_random = _np.random.default_rng()
        return self._np_random

    @np_random.setter
    def np_random(self, value):
        self._np_random = value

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
        board = _np.asarray(d["board"], dtype=_np.float64).reshape(-1, 3)
        padded = _np.zeros((MAX_BLOCKS, 3))
        padded[: len(board)] = board
        mask = _np.zeros(MAX_BLOCKS, dtype=_np.int8)
        mask[: len(board)] = 1
        obs = {"board": padded, "mask": mask, "instruction": d["instruction"]}
        if self.images:
            obs["image"] = d["image"]
        self._board = board
        self._obs = obs
        return obs

    def _open(self):
        if self._core is None:
            raise RuntimeError("the environment is closed")
        return self._core

    def reset(self, *, seed=None, options=None):
        """options: {"split": "dev"|"test"|"train", "index": i} (an instruction; with whole_task a
        task); without an index, one is drawn by np_random (seeded by `seed`). Bad options raise
        ValueError and change nothing."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options {options!r}: a dict of split and index")
        options = dict(options or {})
        unknown = set(options) - {"split", "index"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: split, index")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, _np.integer)) or seed < 0):
            raise ValueError(f"seed {seed!r}: a whole number, 0 or more")
        split_name = options.get("split", self._split_name)
        from . import SPLITS

        if split_name not in SPLITS:
            raise ValueError(f"split {split_name!r}: one of train, dev, test")
        if seed is not None:
            self._np_random = _np.random.default_rng(seed)  # (as gymnasium.utils.seeding.np_random draws)
            self._np_random_seed = int(seed)
        self._use_split(split_name)
        index = options.get("index")
        if index is None:
            split = self.corpus.split(self._split_name)
            index = int(self.np_random.integers(split.num_tasks if self.whole_task else len(split)))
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
        return self.models.predict(observation)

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
            points = {k: _action_point(action[k], k) for k in ("source", "target")}
            grasp = None if action.get("grasp") is None else _action_point(action["grasp"], "grasp")
            action = _core.point_plan(points["source"], points["target"], grasp)
        elif not isinstance(action, _core.Plan):
            raise ValueError(f"an action is a Plan or a dict with source and target, not {type(action).__name__}")
        d = self._open().step(action)
        self._terminated = bool(d["terminated"])
        info = _json.loads(d["record"])
        if self.whole_task:
            info["drift"] = d["drift"]
        return self._observation(d), float(d["reward"]), bool(d["terminated"]), False, info

    def render(self):
        """render_mode "rgb_array": the board now drawn, an (S, S, 3) uint8 array (the observation's
        image when images=True); None without a render mode or before reset()."""
        if self.render_mode is None or self._obs is None:
            return None
        if "image" in self._obs:
            return self._obs["image"]
        from . import render as draw

        return draw(self._board, view=self._view, size=self._image_size)

    def close(self):
        self._core = None


def _action_point(value, what):
    """An action's point: 3 finite numbers in the table's box, or ValueError naming it."""
    try:
        p = _np.asarray(value, dtype=_np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action {what} {value!r}: 3 numbers (metres)") from None
    if p.shape != (3,):
        raise ValueError(f"action {what} {value!r}: 3 numbers (metres), not shape {p.shape}")
    if not _np.all(_np.isfinite(p)):
        raise ValueError(f"action {what} {p.tolist()}: not finite")
    if not (abs(p[0]) <= MAX_ABS_XZ and abs(p[2]) <= MAX_ABS_XZ and MIN_HEIGHT <= p[1] <= MAX_HEIGHT):
        raise ValueError(f"action {what} {p.tolist()}: outside the action space (|x|, |z| <= {MAX_ABS_XZ}, "
                         f"{MIN_HEIGHT} <= y <= {MAX_HEIGHT} m)")
    return p
