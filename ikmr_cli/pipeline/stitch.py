"""Stitch a clip's overlapping output windows back into one sequence with a cross-fade.

Neighbouring windows share ``overlap`` frames. Over the shared frames the earlier window's weight falls
linearly while the later one's rises, the two summing to one, so that a signal every window agrees on
(a constant, a linear ramp) comes back exactly and disagreements are faded in rather than cut. With
``blend=False`` the later window takes over at the middle of the overlap (a hard seam), which is what
the seam metric compares blending against.
"""

from __future__ import annotations

import numpy as np

from ikmr_cli.pipeline.windows import WindowSpec, window_starts


def window_weights(n_windows: int, spec: WindowSpec, *, blend: bool = True) -> np.ndarray:
    """Per-frame weight of each window, shape (W, length); overlapping weights sum to one."""
    o, length = spec.overlap, spec.length
    k = np.arange(o)
    rise = (k + 1) / (o + 1) if blend else (k >= o // 2).astype(np.float64)
    w = np.ones((n_windows, length))
    if n_windows > 1 and o:
        w[1:, :o] = rise
        w[:-1, length - o :] = 1.0 - rise
    return w


def stitch(windows: np.ndarray, n_frames: int, spec: WindowSpec, *, blend: bool = True) -> np.ndarray:
    """Blend windows (W, length, ...) cut by ``cut_windows`` back into one clip (n_frames, ...).

    Windows ``m`` apart (``m * stride >= length``) do not overlap, so each of the ``m`` interleaved sets
    is laid end to end (zero-padded to ``m * stride`` frames) and added in one slice: ``m`` vectorised
    adds per clip, no per-window loop.
    """
    n_win, length = windows.shape[:2]
    if length != spec.length:
        raise ValueError(f"windows have length {length}, the spec says {spec.length}")
    need = window_starts(n_frames, spec).shape[0]
    if need != n_win:
        raise ValueError(f"{n_win} windows cannot make a clip of {n_frames} frames ({need} needed)")
    w = window_weights(n_win, spec, blend=blend)
    flat = windows.reshape(n_win, length, -1)
    stride = spec.stride
    sets = -(-length // stride)
    period = sets * stride
    total = (n_win + sets) * stride + period
    acc = np.zeros((total, flat.shape[2]))
    norm = np.zeros(total)
    for r in range(min(sets, n_win)):
        part, wr = flat[r::sets], w[r::sets]
        k = part.shape[0]
        pad = np.zeros((k, period, flat.shape[2]))
        pad[:, :length] = part * wr[..., None]
        padw = np.zeros((k, period))
        padw[:, :length] = wr
        start = r * stride
        acc[start : start + k * period] += pad.reshape(k * period, -1)
        norm[start : start + k * period] += padw.ravel()
    out = acc[:n_frames] / norm[:n_frames, None]
    return out.astype(windows.dtype, copy=False).reshape(n_frames, *windows.shape[2:])
