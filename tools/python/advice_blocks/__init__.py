"""advice-blocks from Python: the blocks-world corpus, trained models, the episode environment and
the renderer.

A thin layer over the C++ libraries (advice_blocks._core): it converts arguments and results and
calls; every figure comes from the same code as the `blocks` program, and errors carry the same
messages (ValueError for bad values, RuntimeError for files that cannot be used).

Thread safety: each Corpus, Models and Env object is used by one thread at a time; different
objects may be used from different threads at once (the GIL is released during loading,
prediction, physics and rendering, so such threads run in parallel). `render` is safe from any
thread.
"""

import json as _json
import warnings as _warnings

import numpy as _np

from . import _core
from ._core import Plan
from ._version import __version__
from .env import Env
from .vector import VectorEnv

__all__ = ["Corpus", "Models", "Env", "VectorEnv", "Plan", "render", "write_png", "read_png", "compare", "BLOCK_SIDE",
           "__version__"]

BLOCK_SIDE = 0.1524  # m: errors are distances divided by this
MAX_IMAGE_SIDE = 8192  # px, as the renderer allows
SPLITS = ("train", "dev", "test")


class Corpus:
    """The Bisk et al. (2016) blank-blocks corpus.

    data_dir: the folder with trainset_blank.json.gz and its siblings; None searches as the
    program does ($BLOCKS_DATA, ./data/, ../shared/data/bisk2016/). verify: check each split's
    file against the folder's SHA256SUMS when it has one (RuntimeError naming a file that does not
    match); False is the program's --no-verify.
    """

    def __init__(self, data_dir=None, verify=True):
        if not isinstance(verify, bool):
            raise TypeError(f"verify must be True or False, not {type(verify).__name__}")
        try:
            self.data_dir = _core.find_data_dir(None if data_dir is None else str(data_dir))
        except RuntimeError as e:  # the program's words for its flag, said for Python
            raise RuntimeError(str(e).replace("Pass --data DIR", "Pass Corpus(data_dir=DIR)")
                               .replace("--data ", "data_dir ", 1)) from None
        self._verify = verify
        self._splits = {}

    def split(self, name):
        """The split `name` (train, dev or test), loaded once: len(), example(i), gold(), moves."""
        if name not in SPLITS:
            raise ValueError(f"split {name!r}: one of train, dev, test")
        if name not in self._splits:
            self._splits[name] = _core.load_split(self.data_dir, name, self._verify)
        return self._splits[name]

    @property
    def splits(self):
        return {name: self.split(name) for name in SPLITS}

    def example(self, split, index):
        """One instruction: board (n, 3) in metres, instruction, gold source and target, task and move."""
        s = self.split(split)
        i = _index(index, "index")
        if not 0 <= i < len(s):
            raise IndexError(f"index {i} outside the {split} split (0..{len(s) - 1})")
        return s.example(i)

    def examples(self, split):
        s = self.split(split)
        return (s.example(i) for i in range(len(s)))

    def stats(self, min_count=2):
        """What `blocks data stats --json` prints: sizes, vocabulary, unknown-word rates, trivial baselines."""
        j = _json.loads(_core.corpus_stats(self.split("train"), self.split("dev"), self.split("test"), int(min_count)))
        j["data"] = self.data_dir
        return j


def _text(value, what):
    if not isinstance(value, str):
        raise TypeError(f"{what} must be a str, not {type(value).__name__}")
    return value


def _index(value, what):
    """A whole number in 0..size-1 (bools and floats refused), with the program's wording."""
    if isinstance(value, bool) or not isinstance(value, (int, _np.integer)):
        raise TypeError(f"{what} must be a whole number, not {type(value).__name__}")
    return int(value)


def _board_and_instruction(board, instruction):
    """A board ((n, 3) metres) and its instruction, or an Env's observation (its mask's rows, its
    instruction unless one is given)."""
    if isinstance(board, dict):
        if "board" not in board or "mask" not in board:
            raise ValueError("an observation is a dict with 'board' and 'mask' (as Env gives it)")
        rows = _np.asarray(board["mask"]).astype(bool)
        if instruction is None:
            instruction = board.get("instruction")
        board = _np.asarray(board["board"], dtype=float)[rows]
    return _np.asarray(board, dtype=float), instruction


def _split_of(split, corpus):
    if isinstance(split, str):
        return (corpus or Corpus()).split(split)
    return split


class Models:
    """A trained model pair (a folder written by `blocks train`, `table` or `demo`), or an ensemble of
    pairs (a folder written by `blocks ensemble`), which predicts as one model."""

    def __init__(self, core):
        self._core = core

    @classmethod
    def load(cls, dir, regions=None, advisor=None, corrective=None, threads=1, allow_unfinished=False):
        """Loads DIR's source and target models (and their grounding models). regions: region
        classifiers for M7/M8; advisor: a no-person pair that self-generates advice; threads:
        single-instruction prediction threads (never changes a result). Models whose training did
        not finish (killed mid-way) raise RuntimeError naming the model and its epochs done, unless
        allow_unfinished=True: then a warning (RuntimeWarning) says so, and .unfinished tells why."""
        if not isinstance(allow_unfinished, bool):
            raise TypeError(f"allow_unfinished must be True or False, not {type(allow_unfinished).__name__}")
        core = _core.ModelSet.load(str(dir), str(regions or ""), str(advisor or ""), str(corrective or ""), int(threads),
                                   allow_unfinished)
        if core.unfinished:
            _warnings.warn(core.unfinished + "; using the models as they are (allow_unfinished=True)", RuntimeWarning,
                           stacklevel=2)
        return cls(core)

    name = property(lambda self: self._core.name)
    dir = property(lambda self: self._core.dir)
    advice = property(lambda self: self._core.advice)
    takes_advice = property(lambda self: self._core.takes_advice)
    fingerprint = property(lambda self: self._core.fingerprint)
    unfinished = property(lambda self: self._core.unfinished)  # "" when every model's training finished
    ensemble_size = property(lambda self: self._core.ensemble_size)  # members of an ensemble; 0 for one pair

    def predict(self, board, instruction=None, allow_unknown_words=False):
        """The plan for one instruction on a board ((n, 3) metres), or for an Env's observation
        (`predict(obs)`: its board's present rows and its instruction): .source, .target, .grasp,
        and .known_words, (known, words) of the instruction. An instruction none of whose words the
        models know is a ValueError (every such text gets the same guess) unless allow_unknown_words."""
        board, instruction = _board_and_instruction(board, instruction)
        return self._core.plan(board, _text(instruction, "the instruction"), [], True, bool(allow_unknown_words))

    def advise(self, board, instruction, advice, about=None, follow=True, allow_unknown_words=False):
        """The plan with advice: a sentence or a list of sentences ("the target is in the lower
        left", "move it down a bit"), each about the coordinate its words name (or `about`:
        "source"/"target"); follow=False keeps the network's advised point as it is. Each advice
        step of .coordinate(q)["advice"] says what it was read as ("read_as", "ignored")."""
        if isinstance(advice, str):
            advice = [advice]
        if not isinstance(advice, (list, tuple)):
            raise TypeError(f"advice must be a str or a list of str, not {type(advice).__name__}")
        if about not in (None, "auto", "source", "target"):
            raise ValueError(f"about {about!r}: source, target or None (from the advice's words)")
        given = [(_text(a, "each piece of advice"), about or "auto") for a in advice]
        board, instruction = _board_and_instruction(board, instruction)
        return self._core.plan(board, _text(instruction, "the instruction"), given, bool(follow), bool(allow_unknown_words))

    def predict_split(self, split="test", corpus=None, protocol="none", follow=True, seed=1):
        """Every instruction of a split (batched): (source, target), each (N, 3). protocol "none": the
        networks alone; "M5" ... "M9": the final points of that protocol, advice when wrong, as
        `blocks eval` and `blocks table` run it (the same seeding rule; follow=False: the networks'
        advised points)."""
        return self._core.predict_split(_split_of(split, corpus), str(protocol), bool(follow), int(seed))

    def ground(self, advice, points):
        """A sentence read at points ((n, 3) metres): restrictive advice gives {"inside": (n,)
        probabilities}, corrective advice {"corrected": (n, 3)}."""
        return self._core.ground(_text(advice, "advice"), _np.atleast_2d(_np.asarray(points, dtype=float)))


def render(board, view="top", size=512):
    """A board ((n, 3) metres) drawn offscreen: an (size, size, 3) uint8 array."""
    if isinstance(size, bool) or not isinstance(size, (int, _np.integer)) or not 1 <= size <= MAX_IMAGE_SIDE:
        raise ValueError(f"size {size!r}: a whole number of pixels, 1..{MAX_IMAGE_SIDE}")
    return _core.render_board(_np.asarray(board, dtype=float), _text(view, "view"), int(size))


def write_png(image, path):
    """Writes an (H, W, 3) uint8 image as PNG (whole, through a temporary file)."""
    image = _np.asarray(image)
    if image.dtype != _np.uint8:
        raise ValueError(f"an image is an (H, W, 3) uint8 array, not {image.dtype} (scale and convert it first)")
    _core.write_png(image, str(path))


def read_png(path):
    return _core.read_png(str(path))


def compare(base, new, fail_if_worse=False, figures=None, margin=None, success_margin=None, model_base="", model_new="",
            draws=2000, seed=1):
    """`blocks compare BASE NEW [--fail-if-worse]`: two files of rows (eval --json, score.json,
    simulate's summary.json, or a folder holding one) paired on the same instructions. Returns what
    --json writes: each figure's A - B (A = base) with its 95% interval, and with fail_if_worse the
    verdict in ["gate"] (["gate"]["worse"]: True when new is worse than base beyond doubt on a figure;
    each figure's new - base interval in ["gate"]["figures"]). figures, margin (block lengths) and
    success_margin (points) as the program's --figures, --margin, --success-margin (defaults in
    `blocks compare --help`). ValueError / RuntimeError with the program's messages."""
    if figures is None:
        figures = []
    elif isinstance(figures, str):
        figures = [f for f in figures.split(",")]
    return _json.loads(_core.compare(str(base), str(new), bool(fail_if_worse), [_text(f, "a figure") for f in figures],
                                     None if margin is None else float(margin),
                                     None if success_margin is None else float(success_margin),
                                     _text(model_base, "model_base"), _text(model_new, "model_new"), int(draws), int(seed)))


def _register_with_gymnasium():
    try:
        import gymnasium
    except ImportError:
        return
    if "AdviceBlocks-v0" not in gymnasium.registry:
        gymnasium.register(id="AdviceBlocks-v0", entry_point="advice_blocks.env:Env")


_register_with_gymnasium()
