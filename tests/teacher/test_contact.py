"""Planted feet: a foot the source plants is held still, on its lowest height, with no jumps."""

from __future__ import annotations

import numpy as np

from ikmr_cli.teacher.contact import contact_runs, plant_feet

FPS = 30.0


def _stepping_foot() -> np.ndarray:
    """One ankle (T, 1, 3): planted for 30 frames while drifting 1 cm/frame, then lifted 20 cm."""
    t = np.arange(60)
    pos = np.zeros((60, 1, 3))
    pos[:, 0, 0] = 0.01 * t
    pos[:, 0, 2] = 0.08 + np.where(t < 30, 0.0, 0.2 * np.sin(np.pi * np.clip(t - 30, 0, 29) / 29))
    return pos


def test_contact_runs():
    assert contact_runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert contact_runs(np.zeros(3, bool)) == []


def test_planted_foot_holds_still_and_never_sinks():
    src = _stepping_foot()
    out, contact = plant_feet(src, FPS)
    run = contact[:, 0]
    assert run[2:25].all() and not run[40:50].any()
    inside = np.flatnonzero(run)[3:-3]
    speed = np.linalg.norm(np.diff(out[inside, 0, :2], axis=0), axis=-1) * FPS
    assert speed.max() < 1e-9  # the source drifts 30 cm/s there
    assert out[..., 2].min() >= src[..., 2].min() - 1e-12
    # ramps: the 15 cm the source drifted is caught up over 3 frames, never in one jump
    assert np.abs(np.diff(out[:, 0, 0])).max() < 0.08
    np.testing.assert_allclose(out[45:, 0], src[45:, 0])  # far from contact the source is untouched
