"""Fixed-length, overlapping windows over a clip, and batches of windows packed across clips.

The model sees windows of ``length`` frames; neighbours share ``overlap`` frames so that the stitcher
can cross-fade between them. A clip shorter than one window, and the tail of any clip, are padded by
repeating the last frame (the padded frames are dropped again when stitching).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator
from dataclasses import dataclass, field
from itertools import groupby

import numpy as np


@dataclass(frozen=True)
class WindowSpec:
    """Window length and overlap in frames at the model rate."""

    length: int = 64
    overlap: int = 16

    def __post_init__(self) -> None:
        if self.length < 1 or not 0 <= self.overlap < self.length:
            raise ValueError(f"bad window spec: length={self.length}, overlap={self.overlap}")

    @property
    def stride(self) -> int:
        return self.length - self.overlap


def num_windows(n_frames: int, spec: WindowSpec) -> int:
    """How many windows cover ``n_frames`` (at least one; the last one may be padded)."""
    if n_frames <= spec.length:
        return 1
    return 1 + -(-(n_frames - spec.length) // spec.stride)


def window_starts(n_frames: int, spec: WindowSpec) -> np.ndarray:
    """First frame of each window, shape (W,)."""
    return np.arange(num_windows(n_frames, spec)) * spec.stride


def cut_windows(x: np.ndarray, spec: WindowSpec) -> np.ndarray:
    """Cut a per-frame array (T, ...) into windows (W, length, ...), padding with the last frame."""
    n = x.shape[0]
    if n == 0:
        raise ValueError("cannot cut windows from an empty clip")
    idx = window_starts(n, spec)[:, None] + np.arange(spec.length)[None, :]
    return x[np.minimum(idx, n - 1)]


@dataclass
class Batch:
    """A batch of windows from one or more clips: inputs plus, per window, (clip key, window index)."""

    xa: np.ndarray  # (B, length, Ca)
    sa: np.ndarray  # (B, 22, 3)
    keys: list[Hashable]
    index: np.ndarray  # (B,) window index within its clip

    def parts(self) -> Iterator[tuple[Hashable, slice]]:
        """``(clip key, rows of this batch)`` per clip: a clip's windows are contiguous in a batch."""
        start = 0
        for key, group in groupby(self.keys):
            stop = start + sum(1 for _ in group)
            yield key, slice(start, stop)
            start = stop


@dataclass
class WindowPacker:
    """Packs windows from many clips into full batches of ``batch`` windows.

    ``add`` queues every window of a clip; ``batches`` yields full batches as soon as enough windows are
    queued, ``take`` hands out what is queued now (up to one batch: the converter runs it rather than
    leave the model idle while the next file is read), and ``flush`` yields the remaining partial batch
    at the end of the stream. At most ``batch - 1`` windows wait between calls, so memory stays bounded
    whatever the dataset size.
    """

    batch: int
    spec: WindowSpec = field(default_factory=WindowSpec)
    _xa: list[np.ndarray] = field(default_factory=list, init=False)
    _sa: list[np.ndarray] = field(default_factory=list, init=False)
    _keys: list[Hashable] = field(default_factory=list, init=False)
    _index: list[np.ndarray] = field(default_factory=list, init=False)
    _pending: int = field(default=0, init=False)

    def add(self, key: Hashable, xa: np.ndarray, sa: np.ndarray) -> int:
        """Queue the windows of one clip (features (T, Ca), skeleton (22, 3)); returns its window count."""
        return self.add_windows(key, cut_windows(xa, self.spec), sa)

    def add_windows(self, key: Hashable, wins: np.ndarray, sa: np.ndarray) -> int:
        """Queue one clip's windows cut already (``cut_windows``: (W, length, Ca)); returns W."""
        n = wins.shape[0]
        self._xa.append(wins)
        self._sa.append(np.broadcast_to(sa, (n, *sa.shape)))
        self._keys.extend([key] * n)
        self._index.append(np.arange(n))
        self._pending += n
        return n

    @property
    def pending(self) -> int:
        """Windows queued and not yet handed out."""
        return self._pending

    def take(self) -> Batch:
        """The queued windows now, at most one batch of them."""
        if not self._pending:
            raise ValueError("no windows are queued")
        return self._take(min(self._pending, self.batch))

    def batches(self) -> Iterator[Batch]:
        """Yield every full batch that the queued windows make."""
        while self._pending >= self.batch:
            yield self._take(self.batch)

    def flush(self) -> Iterator[Batch]:
        """Yield the queued windows that remain (the last, partial batch)."""
        yield from self.batches()
        if self._pending:
            yield self.take()

    def _take(self, n: int) -> Batch:
        xa, sa, index = (np.concatenate(a) for a in (self._xa, self._sa, self._index))
        keys = self._keys
        self._xa, self._sa, self._index = [xa[n:]], [sa[n:]], [index[n:]]
        self._keys = keys[n:]
        self._pending -= n
        return Batch(xa=xa[:n], sa=np.ascontiguousarray(sa[:n]), keys=keys[:n], index=index[:n])
