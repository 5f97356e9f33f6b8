"""Filters over time for clips laid end to end (the refinement's frames): a low-pass, per-frame steps, and
the steadying of a correction where it would make a joint or the root jump between frames.

Every function takes ``lengths``, the frame counts of the clips concatenated along axis 0, and never mixes
frames of two clips.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation

from ikmr_cli.jit import JIT
from ikmr_cli.robot import kernels


def smooth_clips(x: np.ndarray, lengths: Sequence[int], sigma: float) -> np.ndarray:
    """Each clip of ``x`` (N, ...) low-passed along axis 0 by a Gaussian of std ``sigma`` frames (0: as is):
    scipy's ``gaussian_filter1d(..., mode="nearest")`` of each clip bit for bit, every clip and column in one
    compiled pass (``_gaussian_rows``; the refinement filters hundreds of short clips a call)."""
    if sigma <= 0:
        return x
    rows = np.ascontiguousarray(x, dtype=np.float64).reshape(len(x), math.prod(x.shape[1:]))
    out = _gaussian_rows(rows, np.asarray(lengths, dtype=np.int64), _gaussian_weights(sigma))
    return out.reshape(x.shape).astype(x.dtype, copy=False)


def _gaussian_weights(sigma: float, truncate: float = 4.0) -> np.ndarray:
    """The centre and one side (radius + 1,) of scipy's Gaussian kernel of std ``sigma`` truncated at
    ``truncate`` stds: ``exp(-x^2 / 2 sigma^2)`` over its sum, the same operations in the same order."""
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (sigma * sigma) * x**2)
    return (phi / phi.sum())[radius:]


@njit(**JIT)
def _gaussian_rows(x: np.ndarray, lengths: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rows (N, C) of clips of ``lengths`` laid end to end, each column of each clip correlated with the
    symmetric kernel of centre and side ``weights`` (R + 1,), edges held (scipy's "nearest"), summed as
    scipy's symmetric correlation sums them: the centre's product, then the pairs from the outermost in.
    Each clip's rows are copied into a buffer padded with R copies of its end rows, and every two taps are
    one pass over the clip's values (rows one after another, in vector lanes)."""
    out = np.empty_like(x)
    r, c = len(weights) - 1, x.shape[1]
    buf = np.empty(((int(lengths.max()) if len(lengths) else 0) + 2 * r) * c)
    rows, flat = x.reshape(-1), out.reshape(-1)
    start = 0
    for n in lengths:
        first, size = start * c, n * c
        if n:
            for i in range(r):
                buf[i * c:(i + 1) * c] = rows[first:first + c]
                buf[(r + n + i) * c:(r + n + i + 1) * c] = rows[first + size - c:first + size]
        buf[r * c:r * c + size] = rows[first:first + size]
        acc, mid = flat[first:first + size], buf[r * c:r * c + size]
        for k in range(size):
            acc[k] = mid[k] * weights[0]
        for j in range(r, 1, -2):  # two taps a pass, the outer first
            w, before, after = weights[j], buf[(r - j) * c:(r - j) * c + size], buf[(r + j) * c:(r + j) * c + size]
            w2, before2, after2 = (weights[j - 1], buf[(r - j + 1) * c:(r - j + 1) * c + size],
                                   buf[(r + j - 1) * c:(r + j - 1) * c + size])
            for k in range(size):
                acc[k] = (acc[k] + (before[k] + after[k]) * w) + (before2[k] + after2[k]) * w2
        if r % 2:
            before, after = buf[(r - 1) * c:(r - 1) * c + size], buf[(r + 1) * c:(r + 1) * c + size]
            for k in range(size):
                acc[k] += (before[k] + after[k]) * weights[1]
        start += n
    return out


def spread_share(near: np.ndarray, lengths: Sequence[int], spread: float) -> np.ndarray:
    """1 where ``near`` (N, ...) bool, and on the frames around it falling off as a Gaussian of std ``spread``
    frames (an isolated frame's neighbours at d frames keep exp(-d^2 / 2 spread^2))."""
    keep = near.astype(np.float64)
    if spread > 0 and near.any():
        keep = np.maximum(np.minimum(smooth_clips(keep, lengths, spread) * (np.sqrt(2.0 * np.pi) * spread), 1.0),
                          keep)
    return keep


def kept_sharp(step: np.ndarray, keep: np.ndarray, lengths: Sequence[int], sigma: float) -> np.ndarray:
    """``step`` (N, V) with the share ``1 - keep`` (N, V) of it low-passed over ``sigma`` frames."""
    if sigma <= 0:
        return step
    return keep * step + (1.0 - keep) * smooth_clips(step, lengths, sigma)


@dataclass(frozen=True)
class CoarseGrid:
    """Every ``stride``-th frame of each clip (and its last): where the refinement's smoothed steps are
    solved. A step low-passed over a few frames has nothing finer than that grid, so the frames between take
    the linear interpolation of their neighbours' steps."""

    frames: np.ndarray  # (M,) the frames solved
    left: np.ndarray  # (N,) each frame's solved neighbour at or before it (a row of ``frames``)
    right: np.ndarray  # (N,) and at or after it
    frac: np.ndarray  # (N, 1) the way from left to right

    def spread(self, x: np.ndarray) -> np.ndarray:
        """Values (M, C) on the solved frames -> (N, C) on every frame."""
        return kernels.lerp_rows(np.ascontiguousarray(x, dtype=np.float64), self.left, self.right, self.frac[:, 0])


def coarse_grid(lengths: Sequence[int], stride: int) -> CoarseGrid:
    lengths = np.asarray(lengths, dtype=np.int64)
    last = lengths - 1
    multiples = last // stride + 1  # a clip's grid: its frames at multiples of the stride, then its last if none
    size = multiples + (last % stride != 0)
    start, solved = np.cumsum(lengths) - lengths, np.cumsum(size) - size  # each clip's first frame and grid row
    row = np.arange(size.sum()) - np.repeat(solved, size)
    frames = np.repeat(start, size) + np.minimum(row * stride, np.repeat(last, size))
    at = np.arange(lengths.sum()) - np.repeat(start, lengths)  # each frame's index in its clip
    clip_multiples, clip_last = np.repeat(multiples, lengths), np.repeat(last, lengths)
    hi = np.minimum(-(-at // stride), clip_multiples - (clip_last % stride == 0))  # the first grid row at or after
    frame_of = lambda rows: np.where(rows < clip_multiples, rows * stride, clip_last)  # noqa: E731
    lo = np.where(frame_of(hi) == at, hi, hi - 1)
    base = np.repeat(solved, lengths)
    return CoarseGrid(frames, base + lo, base + hi,
                      ((at - frame_of(lo)) / np.maximum(frame_of(hi) - frame_of(lo), 1))[:, None])


def turns(quat: np.ndarray) -> np.ndarray:
    """Rotation angle (T - 1, 1) between consecutive wxyz quaternions (T, 4)."""
    return 2.0 * np.arccos(np.clip(np.abs((quat[1:] * quat[:-1]).sum(-1, keepdims=True)), 0.0, 1.0))


def neighbour_steps(x: np.ndarray, lengths: Sequence[int],
                    steps: Callable[[np.ndarray], np.ndarray] = lambda x: np.abs(np.diff(x, axis=0))) -> np.ndarray:
    """Per frame, the larger of the ``steps`` (absolute differences per column, a function of the rows
    either side alone) into and out of that frame, within each clip."""
    step = steps(x)  # (N - 1, C): the steps from each frame to the next, zero from a clip's last to the next's first
    step[np.cumsum(lengths)[:-1] - 1] = 0.0
    jump = np.zeros((len(x), step.shape[1]))
    jump[:-1] = step
    jump[1:] = np.maximum(jump[1:], step)
    return jump


def toward_smooth(change: np.ndarray, jump: np.ndarray, start: float, width: float,
                  lengths: Sequence[int]) -> np.ndarray:
    """The correction blended toward its low-pass where ``jump`` exceeds ``start`` (fully from ``start +
    width``), and on the frames around."""
    weight = np.clip((jump - start) / width, 0.0, 1.0)
    if not weight.any():
        return change
    weight = np.maximum(weight, smooth_clips(weight, lengths, 1.0) * 2.0).clip(0.0, 1.0)
    return weight * smooth_clips(change, lengths, 2.0) + (1.0 - weight) * change


def steady_joints(change: np.ndarray, net: np.ndarray, lengths: Sequence[int], limit: float, cap: float) -> np.ndarray:
    """The joint correction (N, J) to the network's joints ``net`` low-passed where it changes by more than
    ``limit`` rad from one frame to the next, then (twice) where the corrected joint steps by more than
    ``cap``: the network's own joint steps come through, but a correction that turns on in one frame (a
    pair going live, a stance starting) cannot add a jump."""
    change = toward_smooth(change, neighbour_steps(change, lengths), limit, limit, lengths)
    for _ in range(2):
        change = toward_smooth(change, neighbour_steps(net + change, lengths), cap, 0.05, lengths)
    return change


def steady_turn(quat: np.ndarray, net: np.ndarray, lengths: Sequence[int], cap: float) -> np.ndarray:
    """The root's rotation (N, 4 wxyz) with its correction to the network's ``net`` (a world rotation
    vector) low-passed where the refined root turns by more than ``cap`` rad from one frame to the next
    (in the clips where it does; the others are returned as they are)."""
    lengths = np.asarray(lengths, dtype=int)
    clip = np.repeat(np.arange(len(lengths)), lengths)
    for _ in range(2):
        jump = neighbour_steps(quat, lengths, turns)
        over = np.bincount(clip, jump[:, 0] > cap, minlength=len(lengths)) > 0
        if not over.any():
            break
        rows = over[clip]
        base = Rotation.from_quat(net[rows], scalar_first=True)
        turn = (Rotation.from_quat(quat[rows], scalar_first=True) * base.inv()).as_rotvec()
        quat = quat.copy()
        quat[rows] = (Rotation.from_rotvec(toward_smooth(turn, jump[rows], cap, 0.05, lengths[over])) * base).as_quat(
            scalar_first=True)
    return quat
