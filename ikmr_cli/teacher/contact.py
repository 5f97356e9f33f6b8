"""Foot contact on the scaled targets: feet the source plants stay planted and on the floor.

Contact comes from the scaled source (``metrics.foot_contact`` on each ankle's height above its
lowest point in the clip). During a contact run the ankle target holds the run's mean horizontal
position (the source's own drift is not copied) and the clip's lowest height, i.e. the floor (no
bobbing, and no stance foot left hovering where the source's floor is uneven); a short
linear ramp on both sides of a run blends into the free target, so the target never jumps. No ankle
target is lower than the clip's lowest planted height, so a foot is never asked to sink.
"""

from __future__ import annotations

import numpy as np

from ikmr_cli.metrics import foot_contact

RAMP_S = 0.1  # blend time on each side of a contact run


def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``[start, stop)`` frame ranges where ``mask`` (T,) is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _ramp_weights(frames: int, start: int, stop: int, ramp: int) -> np.ndarray:
    """1 inside ``[start, stop)``, falling linearly to 0 over ``ramp`` frames on each side."""
    t = np.arange(frames)
    gap = np.maximum(start - t, t - (stop - 1)).clip(min=0)
    return np.clip(1.0 - gap / (ramp + 1), 0.0, 1.0)


def plant_feet(ankle_pos: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Planted ankle targets (T, F, 3) and the contact mask (T, F) from scaled ankles (T, F, 3)."""
    lowest = ankle_pos[..., 2].min(axis=0)
    contact = foot_contact(ankle_pos[..., 2] - lowest, fps)
    out = ankle_pos.copy()
    ramp = max(1, int(round(RAMP_S * fps)))
    for f in range(ankle_pos.shape[1]):
        for start, stop in contact_runs(contact[:, f]):
            w = _ramp_weights(len(out), start, stop, ramp)[:, None]
            run = ankle_pos[start:stop, f]
            held = np.append(run[:, :2].mean(axis=0), lowest[f])
            out[:, f] = w * held + (1.0 - w) * out[:, f]
    out[..., 2] = np.maximum(out[..., 2], lowest)
    return out, contact
