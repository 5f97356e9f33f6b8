"""Filters over time for clips laid end to end (the refinement's frames): a low-pass, per-frame steps, and
the steadying of a correction where it would make a joint or the root jump between frames.

Every function takes ``lengths``, the frame counts of the clips concatenated along axis 0, and never mixes
frames of two clips.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ikmr_cli.robot import kernels


def smooth_clips(x: np.ndarray, lengths: Sequence[int], sigma: float) -> np.ndarray:
    """Each clip of ``x`` (N, ...) low-passed along axis 0 by a Gaussian of std ``sigma`` frames (0: as is)."""
    if sigma <= 0:
        return x
    out = np.empty_like(x)
    start = 0
    for n in lengths:
        out[start:start + n] = gaussian_filter1d(x[start:start + n], sigma, axis=0, mode="nearest")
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
    frames, left, right, frac = [], [], [], []
    start = solved = 0  # the clip's first frame, and its first row of ``frames``
    for n in lengths:
        grid = np.unique(np.r_[np.arange(0, n, stride), n - 1])
        at = np.arange(n)
        hi = np.searchsorted(grid, at)  # the first grid frame at or after each frame
        lo = np.where(grid[hi] == at, hi, hi - 1)
        frames.append(start + grid)
        left.append(solved + lo)
        right.append(solved + hi)
        frac.append((at - grid[lo]) / np.maximum(grid[hi] - grid[lo], 1))
        start, solved = start + n, solved + len(grid)
    return CoarseGrid(*(np.concatenate(x).astype(np.int64) for x in (frames, left, right)),
                      np.concatenate(frac)[:, None])


def turns(quat: np.ndarray) -> np.ndarray:
    """Rotation angle (T - 1, 1) between consecutive wxyz quaternions (T, 4)."""
    return 2.0 * np.arccos(np.clip(np.abs((quat[1:] * quat[:-1]).sum(-1, keepdims=True)), 0.0, 1.0))


def neighbour_steps(x: np.ndarray, lengths: Sequence[int],
                    steps: Callable[[np.ndarray], np.ndarray] = lambda x: np.abs(np.diff(x, axis=0))) -> np.ndarray:
    """Per frame, the larger of the ``steps`` (absolute differences per column) into and out of that frame,
    within each clip."""
    jump = np.zeros((len(x), steps(x[:2]).shape[1]))
    start = 0
    for n in lengths:
        step = steps(x[start:start + n])
        jump[start:start + n - 1] = np.maximum(jump[start:start + n - 1], step)
        jump[start + 1:start + n] = np.maximum(jump[start + 1:start + n], step)
        start += n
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
