"""Planted feet: a foot the source plants is held still, on its lowest height, with no jumps."""

from __future__ import annotations

import numpy as np

from ikmr_cli.human import canonical
from ikmr_cli.io.readers import read_motion
from ikmr_cli.robot.flight import run_bounds
from ikmr_cli.teacher.contact import (
    RAMP_S,
    _median,
    between,
    contact_runs,
    horizontal_speed,
    hysteresis,
    plant_feet,
    source_contacts,
)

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
    start, stop = run_bounds(np.array([1, 1, 0, 1], bool))
    assert start.tolist() == [0, 3] and stop.tolist() == [2, 4]


def _planted_run_by_run(ankles: np.ndarray, contact: np.ndarray, ramp: int) -> np.ndarray:
    """``plant_feet``'s definition, one run at a time: each run's held target blended in with a weight of
    1 inside the run falling linearly to 0 over ``ramp`` frames, then nothing below the lowest height."""
    lowest = ankles[..., 2].min(axis=0)
    out = ankles.copy()
    t = np.arange(len(ankles))
    for f in range(ankles.shape[1]):
        for start, stop in contact_runs(contact[:, f]):
            gap = np.maximum(np.maximum(start - t, t - (stop - 1)), 0)
            w = np.clip(1.0 - gap / (ramp + 1), 0.0, 1.0)[:, None]
            held = np.append(ankles[start:stop, f, :2].mean(axis=0), lowest[f])
            near = w[:, 0] > 0
            out[near, f] = (w * held + (1.0 - w) * out[:, f])[near]
    out[..., 2] = np.maximum(out[..., 2], lowest)
    return out


def test_plant_feet_blends_close_runs_in_their_order_on_both_feet() -> None:
    """Runs closer than two ramps (their ramps share frames), runs at the clip's ends, a foot never down
    and a foot always down: the same targets, to the bit, as the run-by-run definition."""
    rng = np.random.default_rng(3)
    ankles = np.cumsum(rng.normal(0.0, 0.01, (80, 4, 3)), axis=0) + [0.0, 0.0, 0.1]
    contact = np.zeros((80, 4), bool)
    contact[[0, 1, 3, 7, 8, 9, 40, 42, 44, 79], 0] = True
    contact[10:30, 1] = contact[33:60, 1] = contact[61:80, 1] = True
    contact[:, 3] = True
    out = plant_feet(ankles, FPS, contact)
    np.testing.assert_array_equal(out, _planted_run_by_run(ankles, contact, round(RAMP_S * FPS)))
    np.testing.assert_array_equal(out[:, 2], ankles[:, 2])  # never down: untouched


def test_median_is_numpys() -> None:
    rng = np.random.default_rng(4)
    for n in (1, 2, 5, 6, 101):
        x = rng.normal(size=n)
        assert _median(x) == np.median(x)


def test_planted_foot_holds_still_and_never_sinks():
    src = _stepping_foot()
    contact = np.zeros((60, 1), bool)
    contact[:30] = True
    out = plant_feet(src, FPS, contact)
    run = contact[:, 0]
    inside = np.flatnonzero(run)[3:-3]
    speed = np.linalg.norm(np.diff(out[inside, 0, :2], axis=0), axis=-1) * FPS
    assert speed.max() < 1e-9  # the source drifts 30 cm/s there
    assert out[..., 2].min() >= src[..., 2].min() - 1e-12
    # ramps: the 15 cm the source drifted is caught up over 3 frames, never in one jump
    assert np.abs(np.diff(out[:, 0, 0])).max() < 0.08
    np.testing.assert_allclose(out[45:, 0], src[45:, 0])  # far from contact the source is untouched


def test_between_keeps_only_frames_with_an_anchor_on_both_sides_in_their_run() -> None:
    within = np.array([1, 1, 1, 1, 1, 0, 1, 1, 1], bool)
    anchor = np.array([1, 0, 0, 1, 0, 0, 0, 0, 1], bool)
    mask = np.array([0, 1, 1, 0, 1, 0, 1, 1, 0], bool)
    assert between(mask, anchor, within).tolist() == [False, True, True] + [False] * 6
    # per column, as the feet are
    two = between(np.stack([mask, mask], 1), np.stack([anchor, ~within], 1), np.stack([within, within], 1))
    assert two[:, 0].tolist() == between(mask, anchor, within).tolist() and not two[:, 1].any()


def test_horizontal_speed_ignores_height() -> None:
    t = np.arange(30) / FPS
    pts = np.zeros((30, 1, 3))
    pts[:, 0, 0] = 0.5 * t
    pts[:, 0, 2] = 0.3 * np.sin(4 * t)
    np.testing.assert_allclose(horizontal_speed(pts, FPS)[8:-8, 0], 0.5, atol=1e-6)  # the ends are low-passed


def test_hysteresis_enters_on_enter_and_leaves_when_stay_fails() -> None:
    enter = np.array([0, 1, 0, 0, 0, 0, 1, 0], bool)
    stay = np.array([0, 1, 1, 1, 0, 1, 1, 1], bool)
    assert hysteresis(enter, stay).tolist() == [False, True, True, True, False, False, True, True]


def test_source_contacts_of_a_real_walk_and_a_real_idle(motions_dir) -> None:
    """A CMU walk: each foot down for about half the frames, alternating (mostly one foot at a time,
    a foot always down); a standing idle: both feet down throughout. Heel contact is part of contact."""
    walk = canonical.joint_positions(read_motion(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh", fps=30.0))
    down = source_contacts(walk, 30.0)
    heel = source_contacts(walk, 30.0, parts=("ankle",))
    assert ((0.35 < down.mean(axis=0)) & (down.mean(axis=0) < 0.8)).all()
    assert down.any(axis=1).mean() > 0.9 and (down.sum(axis=1) == 1).mean() > 0.4
    assert (down | ~heel).all() and heel.sum() < down.sum()
    changes = np.abs(np.diff(down.astype(int), axis=0)).sum()
    assert changes <= 4 * 3 + 2  # about four steps in 2.9 s: no flicker
    idle = canonical.joint_positions(read_motion(motions_dir / "reactidle_bvh" / "000_genuine.bvh", fps=30.0))
    assert source_contacts(idle, 30.0).mean() > 0.95


def test_source_contacts_follow_the_floor_wherever_it_is(motions_dir) -> None:
    walk = canonical.joint_positions(read_motion(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh", fps=30.0))
    moved = walk + np.array([3.0, -2.0, 0.4])
    np.testing.assert_array_equal(source_contacts(moved, 30.0), source_contacts(walk, 30.0))


def test_source_contacts_do_not_depend_on_the_unit(motions_dir) -> None:
    walk = canonical.joint_positions(read_motion(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh", fps=30.0))
    np.testing.assert_array_equal(source_contacts(100 * walk, 30.0, leg=100 * canonical.MEAN_LEG_M),
                                  source_contacts(walk, 30.0))
