"""The spaces the environment declares, as Gymnasium defines them, for where Gymnasium is not
installed (Debian 12 has no package of it): Box, Dict and Text with Gymnasium's attributes and
methods (shape, dtype, low, high, contains, sample, seed), and batch_space for the vector
environment. Where Gymnasium is importable the environment uses gymnasium.spaces instead.
"""

import numpy as _np


class Space:
    def __init__(self, shape=None, dtype=None, seed=None):
        self.shape = None if shape is None else tuple(shape)
        self.dtype = None if dtype is None else _np.dtype(dtype)
        self._np_random = None
        if seed is not None:
            self.seed(seed)

    @property
    def np_random(self):
        if self._np_random is None:
            self.seed()
        return self._np_random

    def seed(self, seed=None):
        self._np_random = _np.random.default_rng(seed)
        return [seed]

    def __contains__(self, x):
        return self.contains(x)


class Box(Space):
    """Points of `shape` between low and high (inclusive), of `dtype`."""

    def __init__(self, low, high, shape=None, dtype=_np.float64, seed=None):
        dtype = _np.dtype(dtype)
        if shape is None:
            shape = _np.shape(low) if _np.ndim(low) else _np.shape(high)
        self.low = _np.full(shape, low, dtype=dtype) if _np.isscalar(low) else _np.asarray(low, dtype=dtype)
        self.high = _np.full(shape, high, dtype=dtype) if _np.isscalar(high) else _np.asarray(high, dtype=dtype)
        super().__init__(shape, dtype, seed)

    def contains(self, x):
        if not isinstance(x, _np.ndarray):
            try:
                x = _np.asarray(x, dtype=self.dtype)
            except (TypeError, ValueError):
                return False
        return bool(x.shape == self.shape and _np.can_cast(x.dtype, self.dtype) and _np.all(x >= self.low) and _np.all(x <= self.high))

    def sample(self):
        if _np.issubdtype(self.dtype, _np.integer):
            return self.np_random.integers(self.low, self.high, endpoint=True, size=self.shape).astype(self.dtype)
        low = _np.where(_np.isfinite(self.low), self.low, -1.0)
        high = _np.where(_np.isfinite(self.high), self.high, 1.0)
        return self.np_random.uniform(low, high, size=self.shape).astype(self.dtype)

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


class Text(Space):
    """Strings of min_length..max_length characters, each in `charset`."""

    def __init__(self, max_length, min_length=1, charset=None, seed=None):
        self.max_length, self.min_length = int(max_length), int(min_length)
        self.character_set = frozenset(charset if charset is not None else
                                       "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789")
        self._characters = sorted(self.character_set)
        super().__init__(None, str, seed)

    def contains(self, x):
        return isinstance(x, str) and self.min_length <= len(x) <= self.max_length and all(c in self.character_set for c in x)

    def sample(self):
        n = int(self.np_random.integers(self.min_length, self.max_length + 1))
        return "".join(self._characters[i] for i in self.np_random.integers(0, len(self._characters), size=n))

    def __repr__(self):
        return f"Text({self.min_length}, {self.max_length}, characters={len(self.character_set)})"


class Dict(Space):
    """A dict of named spaces; a point holds exactly those keys."""

    def __init__(self, spaces, seed=None):
        self.spaces = dict(spaces)
        super().__init__(None, None, None)
        if seed is not None:
            self.seed(seed)

    def seed(self, seed=None):
        super().seed(seed)
        for i, s in enumerate(self.spaces.values()):
            s.seed(None if seed is None else seed + i)
        return [seed]

    def __getitem__(self, key):
        return self.spaces[key]

    def keys(self):
        return self.spaces.keys()

    def contains(self, x):
        return isinstance(x, dict) and set(x) == set(self.spaces) and all(s.contains(x[k]) for k, s in self.spaces.items())

    def sample(self):
        return {k: s.sample() for k, s in self.spaces.items()}

    def __repr__(self):
        return "Dict(" + ", ".join(f"{k!r}: {s!r}" for k, s in self.spaces.items()) + ")"


class Tuple(Space):
    """A fixed number of points of given spaces (a batch of Text)."""

    def __init__(self, spaces, seed=None):
        self.spaces = tuple(spaces)
        super().__init__(None, None, seed)

    def contains(self, x):
        return isinstance(x, tuple) and len(x) == len(self.spaces) and all(s.contains(v) for s, v in zip(self.spaces, x))

    def sample(self):
        return tuple(s.sample() for s in self.spaces)


def batch_space(space, n):
    """`n` points of `space` at once, as Gymnasium's vector environments batch them: a Box gains a
    leading axis, a Dict is batched key by key, anything else becomes a Tuple."""
    if isinstance(space, Box):
        return Box(_np.repeat(space.low[None], n, axis=0), _np.repeat(space.high[None], n, axis=0), dtype=space.dtype)
    if isinstance(space, Dict):
        return Dict({k: batch_space(s, n) for k, s in space.spaces.items()})
    return Tuple([space] * n)
