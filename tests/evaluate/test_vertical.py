"""The vertical-motion measures of the evaluation on crafted G1 trajectories (evaluate/vertical.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.evaluate.runner import load_clips
from ikmr_cli.evaluate.vertical import (
    FLIGHT_CLEARANCE_M,
    SourceTrack,
    ballistic_residual,
    flight_frames,
    key_body_distances,
    source_measures,
    source_track,
    standing_height,
    vertical_measures,
)
from ikmr_cli.human import canonical
from ikmr_cli.physics.checks import GRAVITY, check_trajectory
from ikmr_cli.pipeline.guard import height_range
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import load_mj_model
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.teacher.scaling import compute_scaling

FPS = 30.0


def _hop(arc: bool, frames: int = 60, first: int = 20, last: int = 39) -> RobotMotion:
    """The home pose standing, then in the air over frames ``first``-``last``: on the free fall at g that
    leaves the floor one frame before ``first`` and meets it one frame after ``last`` (``arc``), or held
    10 cm up (a body that cannot be in the air)."""
    q = load_mj_model().key("home").qpos
    root = np.tile(q[:3], (frames, 1))
    span = (last - first + 2) / FPS
    tau = (np.arange(first, last + 1) - first + 1) / FPS
    root[first : last + 1, 2] += 0.5 * GRAVITY * tau * (span - tau) if arc else 0.1
    return RobotMotion(FPS, root, np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)), "hop")


def test_flight_frames_need_both_feet_clear_of_the_floor():
    sole = np.array([[0.0, 0.0], [0.03, 0.01], [0.03, 0.025], [FLIGHT_CLEARANCE_M, 0.2]])
    assert flight_frames(sole).tolist() == [False, False, True, False]


def test_ballistic_residual_is_zero_for_a_free_fall_and_one_for_a_held_body():
    t = np.arange(20) / FPS
    flight = np.ones(20, bool)
    fall = 1.0 + 2.0 * t - 0.5 * GRAVITY * t**2
    assert ballistic_residual(fall, flight, FPS) == (pytest.approx(0.0, abs=1e-9), 18)
    assert ballistic_residual(np.full(20, 1.0), flight, FPS) == (pytest.approx(1.0), 18)
    assert ballistic_residual(fall, np.zeros(20, bool), FPS) == (None, 0)


def test_com_moves_with_the_rigid_body():
    hop = _hop(arc=True)
    com = check_trajectory(hop).series["com_height"]
    assert 0.5 < com[0] < hop.root_pos[0, 2]  # below the pelvis of the standing robot
    assert com - com[0] == pytest.approx(hop.root_pos[:, 2] - hop.root_pos[0, 2], abs=1e-9)


def test_a_ballistic_hop_against_a_held_one():
    arc, held = _hop(arc=True), _hop(arc=False)
    source_z = arc.root_pos[:, 2]
    source = SourceTrack(source_z, 2.0 * source_z, np.zeros(len(source_z), bool))
    report = check_trajectory(arc)
    m = vertical_measures(arc, report.series, source, None)
    # The feet are within 2 cm of the floor for the first and last frame of the arc only.
    assert 16 <= m["flight_frames"] <= 20
    assert m["ballistic_residual_g"] == pytest.approx(0.0, abs=1e-6) and m["ballistic_frames"] >= 14
    assert m["pelvis_range_ratio"] == pytest.approx(1.0) and "pelvis_height_err_p95_cm" not in m
    assert m["floor_range_ratio"] == pytest.approx(0.5)
    h = vertical_measures(held, check_trajectory(held).series, source, arc)
    assert h["flight_frames"] == 20 and h["ballistic_residual_g"] == pytest.approx(1.0)
    peak = 0.5 * GRAVITY * (21 / FPS / 2) ** 2  # the arc's apex, half-way through its 21 steps
    assert h["pelvis_range_ratio"] == pytest.approx(0.1 / (peak * 0.99), rel=0.05)  # 1-99 % range
    assert h["pelvis_height_err_p95_cm"] == pytest.approx(100 * np.percentile(
        np.abs(held.root_pos[:, 2] - arc.root_pos[:, 2]), 95))


def test_key_bodies_to_the_teacher_in_the_world_and_in_the_pelvis_frame():
    kin = G1Kinematics()
    teacher = _hop(arc=True)
    moved = _hop(arc=True)
    moved.root_pos[:, 0] += 0.1  # the same pose 10 cm away
    d = key_body_distances(moved, teacher, kin)
    assert d["key_body_world_cm"] == pytest.approx(10.0) and d["key_body_pelvis_cm"] == pytest.approx(0.0, abs=1e-4)
    turned = _hop(arc=True)
    turned.root_quat[:] = Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True)
    d = key_body_distances(turned, teacher, kin)
    assert d["key_body_world_cm"] > 5.0 and d["key_body_pelvis_cm"] == pytest.approx(0.0, abs=1e-4)


def test_source_range_on_a_real_walk_is_its_standing_legs(motions_dir):
    """The walk's mocap floor drifts: its pelvis height range, from its standing legs or above its floor
    line, is well below the raw one (all times the leg ratio); the two agree within a fifth on this clean
    walk, and it has no flight."""
    clip = load_clips(motions_dir, ("amass_like__cmu_02_01_walk_poses",))[0]
    src = source_track(clip.motion)
    raw = clip.motion.root_pos[:, 2] * compute_scaling(
        canonical.canonical_offsets(clip.motion.offsets), load_mj_model(scene=False)).leg_ratio
    assert height_range(src.height) < 0.6 * height_range(raw)
    assert height_range(src.height) == pytest.approx(height_range(src.floor_height), rel=0.2)
    m = source_measures(src, clip.motion.fps)
    assert m["flight_frames"] == 0 and m["ballistic_residual_g"] is None
    assert m["pelvis_range_m"] == pytest.approx(height_range(src.height))


def test_a_rig_that_holds_its_root_still_walks_on_its_legs(motions_dir):
    """The CC3 rig's walk 007_01 keeps its hips at one height and moves its feet up and down: above its
    floor line the scaled pelvis only drifts, while the standing legs give a walk's bob."""
    motion = load_clips(motions_dir / "cmu_cc3_bvh" / "007_01.bvh")[0].motion
    src = source_track(motion)
    assert height_range(motion.root_pos[:, 2]) < 1e-3
    assert height_range(src.height) > 1.3 * height_range(src.floor_height)


def test_a_flight_keeps_the_source_arc_over_the_ground():
    """Outside flights the standing height is the legs' height; in one, the floor-line height moved by
    the gap interpolated from take-off to landing (a ground that rises 2 cm over the flight)."""
    floor = np.array([0.7, 0.7, 0.8, 0.9, 0.8, 0.7, 0.7])
    legs = np.array([0.72, 0.72, 0.0, 0.0, 0.0, 0.74, 0.74])
    flight = np.array([0, 0, 1, 1, 1, 0, 0], bool)
    z = standing_height(floor, legs, flight)
    assert z[[0, 1, 5, 6]].tolist() == legs[[0, 1, 5, 6]].tolist()
    assert z[2:5] == pytest.approx(floor[2:5] + [0.025, 0.03, 0.035])
