"""The source's flights and its pelvis height rebuilt from its feet (``contact.source_vertical``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import SMPL_JOINTS
from ikmr_cli.io.readers import read_motion
from ikmr_cli.robot.flight import contact_runs
from ikmr_cli.teacher.contact import root_noise, source_vertical

FPS = 30.0
JUMP = "amass_like/cmu_131_08_poses.npz"  # jump, stop: one standing jump
WALK = "amass_like/cmu_02_01_walk_poses.npz"
FEET = [SMPL_JOINTS.index(j) for j in ("left_ankle", "right_ankle", "left_foot", "right_foot")]


def _positions(motions_dir: Path, name: str, noise: float = 0.0) -> tuple[np.ndarray, float]:
    motion = read_motion(motions_dir / name, fps=FPS)
    pos = canonical.joint_positions(motion)
    if noise:
        pos = pos + np.random.default_rng(0).normal(0.0, noise, (len(pos), 1, 3))  # noise on the root moves all
    return pos, canonical.leg_length(motion.offsets)


def test_a_jump_has_one_flight_at_its_apex_and_a_walk_none(motions_dir: Path) -> None:
    pos, leg = _positions(motions_dir, JUMP)
    flight, height = source_vertical(pos, FPS, leg)
    (start, stop), = contact_runs(flight)
    assert 12 <= stop - start <= 22  # 0.4-0.7 s in the air
    apex = int(np.argmax(pos[:, 0, 2]))
    assert start < apex < stop
    # in the air the height is one free fall from take-off to landing
    path = height[start - 1:stop + 1]
    np.testing.assert_allclose(np.diff(path, 2) * FPS ** 2, -9.81 * leg / canonical.MEAN_LEG_M, rtol=1e-6)
    walk, walk_leg = _positions(motions_dir, WALK)
    assert not source_vertical(walk, FPS, walk_leg)[0].any()


def test_root_noise_reaches_neither_the_stance_height_nor_the_flights(motions_dir: Path) -> None:
    """5 cm of white noise on the root: the walk's rebuilt height stays within a few mm of the clean one
    (it comes from the legs), the walk gains no flight, the jump keeps its flight."""
    walk, leg = _positions(motions_dir, WALK)
    clean = source_vertical(walk, FPS, leg)[1]
    noisy_flight, noisy = source_vertical(_positions(motions_dir, WALK, 0.05)[0], FPS, leg)
    assert not noisy_flight.any()
    drift = (noisy - clean) - np.median(noisy - clean)  # the floor's fit may move as a whole
    assert np.abs(drift).mean() < 0.01
    pos, jump_leg = _positions(motions_dir, JUMP)
    clean_flight = source_vertical(pos, FPS, jump_leg)[0]
    noisy_jump = source_vertical(_positions(motions_dir, JUMP, 0.05)[0], FPS, jump_leg)[0]
    assert (clean_flight & noisy_jump).sum() >= 0.7 * clean_flight.sum()


def test_feet_held_up_without_a_rise_are_no_flight(motions_dir: Path) -> None:
    """Both feet up while the pelvis stays (a body on its hands, as in a cartwheel): no free fall."""
    walk, leg = _positions(motions_dir, WALK)
    held = walk.copy()
    held[30:45, FEET, 2] += 0.15
    flight, height = source_vertical(held, FPS, leg)
    assert not flight.any()
    assert np.ptp(height[30:45]) < 0.1  # the pelvis is not pulled down to put the lifted feet on the floor


def test_root_noise_estimate() -> None:
    t = np.arange(300) / FPS
    smooth = 0.9 + 0.2 * np.sin(2 * np.pi * t)  # a 1 Hz bob of 20 cm
    assert root_noise(smooth) < 0.002
    noisy = smooth + np.random.default_rng(1).normal(0.0, 0.02, len(t))
    assert root_noise(noisy) == pytest.approx(0.02, rel=0.2)
