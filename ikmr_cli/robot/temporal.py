"""Filters over time for clips laid end to end (the refinement's frames): a low-pass, per-frame steps, and
the steadying of a correction where it would make a joint or the root jump between frames.

Every function takes ``lengths``, the frame counts of the clips concatenated along axis 0, and never mixes
frames of two clips.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation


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
    vector) low-passed where the refined root turns by more than ``cap`` rad from one frame to the next."""
    base = Rotation.from_quat(net, scalar_first=True)
    for _ in range(2):
        jump = neighbour_steps(quat, lengths, turns)
        if jump.max(initial=0.0) <= cap:
            break
        turn = (Rotation.from_quat(quat, scalar_first=True) * base.inv()).as_rotvec()
        quat = (Rotation.from_rotvec(toward_smooth(turn, jump, cap, 0.05, lengths)) * base).as_quat(
            scalar_first=True)
    return quat
