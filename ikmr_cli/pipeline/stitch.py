"""Stitch a clip's overlapping output windows back into one sequence with a cross-fade.

Neighbouring windows share ``overlap`` frames. Over the shared frames the earlier window's weight falls
linearly while the later one's rises, the two summing to one, so that a signal every window agrees on
(a constant, a linear ramp) comes back exactly and disagreements are faded in rather than cut. With
``blend=False`` the later window takes over at the middle of the overlap (a hard seam), which is what
the seam metric compares blending against.
"""

from __future__ import annotations

import numpy as np
import torch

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
    """Blend windows (W, length, ...) cut by ``cut_windows`` back into one clip (n_frames, ...)."""
    n_win, length = windows.shape[:2]
    if length != spec.length:
        raise ValueError(f"windows have length {length}, the spec says {spec.length}")
    starts = window_starts(n_frames, spec)
    if starts.shape[0] != n_win:
        raise ValueError(f"{n_win} windows cannot make a clip of {n_frames} frames ({starts.shape[0]} needed)")
    w = window_weights(n_win, spec, blend=blend)
    idx = (starts[:, None] + np.arange(length)[None, :]).ravel()
    keep = idx < n_frames  # the padding of the last window is dropped
    wk = w.ravel()[keep]
    flat = torch.from_numpy(windows.reshape(n_win * length, -1)[keep] * wk[:, None])
    acc = torch.zeros((n_frames, flat.shape[1]), dtype=torch.float64)
    acc.index_add_(0, torch.from_numpy(idx[keep]), flat)  # torch: ~10x faster than np.add.at
    norm = np.bincount(idx[keep], weights=wk, minlength=n_frames)
    out = acc.numpy() / norm[:, None]
    return out.astype(windows.dtype, copy=False).reshape(n_frames, *windows.shape[2:])
