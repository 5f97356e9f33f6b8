"""Feasibility checks on crafted G1 trajectories (the home keyframe, with one thing broken each time)."""

from __future__ import annotations

import json
from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch

from ikmr_cli import paths
from ikmr_cli.io.readers import read_motion
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.physics.checks import (
    FAIL,
    GRAVITY,
    PASS,
    SKIP,
    CheckThresholds,
    ballistic,
    check_trajectory,
    frame_ranges,
    free_fall_error,
)
from ikmr_cli.physics.sweep import contact_track, finite_difference_qvel_qacc
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion

J = {name: i for i, name in enumerate(DOF_ORDER)}
T = 40


@pytest.fixture(scope="module")
def home_qpos() -> np.ndarray:
    return load_mj_model().key("home").qpos.copy()


def standing(home_qpos: np.ndarray, frames: int = T, fps: float = 30.0) -> RobotMotion:
    q = home_qpos
    return RobotMotion(
        fps, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)), "crafted"
    )


def test_home_pose_passes_every_check(home_qpos):
    report = check_trajectory(standing(home_qpos))
    assert [r.status for r in report.results] == [PASS] * len(report.results), report.table()
    assert report.passed
    # The legs carry the robot's weight: standing torques are real but well inside the limits.
    torque = report.result("joint_torque")
    assert 0.02 < torque.value < 0.5
    assert np.abs(report.series["torque"][:, J["left_ankle_pitch_joint"]]).min() > 1.0
    json.dumps(report.to_dict())


def test_joint_past_its_limit_in_frames_10_to_20_is_reported_exactly_there(home_qpos):
    motion = standing(home_qpos)
    upper = 2.0944  # left elbow
    motion.dof_pos[10:21, J["left_elbow_joint"]] = upper + 0.05
    report = check_trajectory(motion)
    limits = report.result("joint_limits")
    assert limits.status == FAIL
    assert limits.frames == [(10, 20)]
    assert list(limits.details) == ["left_elbow_joint"]
    assert limits.details["left_elbow_joint"]["frames"] == [(10, 20)]
    assert limits.value == pytest.approx(0.05, abs=1e-6)


def test_pelvis_pushed_5cm_into_the_floor_is_penetration(home_qpos):
    motion = standing(home_qpos)
    motion.root_pos[:, 2] -= 0.05
    ground = check_trajectory(motion).result("ground_penetration")
    assert ground.status == FAIL
    assert ground.value == pytest.approx(0.05, abs=0.002)
    assert ground.frames == [(0, T - 1)]


def test_wrist_pushed_into_the_torso_is_a_self_collision(home_qpos):
    motion = standing(home_qpos)
    motion.dof_pos[10:21, J["left_shoulder_pitch_joint"]] = -0.3
    motion.dof_pos[10:21, J["left_shoulder_roll_joint"]] = -0.8
    motion.dof_pos[10:21, J["left_elbow_joint"]] = 1.5
    selfc = check_trajectory(motion).result("self_collision")
    assert selfc.status == FAIL
    assert selfc.frames == [(10, 20)]
    assert "left_wrist_pitch_link/torso_link" in selfc.details
    assert selfc.value > 0.02


def test_floating_and_foot_skating(home_qpos):
    fps = 30.0
    motion = standing(home_qpos, frames=60, fps=fps)
    motion.root_pos[20:45, 2] += 0.3  # 25 frames (0.83 s) in the air
    report = check_trajectory(motion)
    floating = report.result("floating")
    assert floating.status == FAIL and floating.frames == [(20, 44)]
    assert floating.value == pytest.approx(25 / fps)
    # Soles hovering 2 cm up are still in contact (inside the 3 cm band): no flight.
    hover = standing(home_qpos, frames=60, fps=fps)
    hover.root_pos[:, 2] += 0.02
    report = check_trajectory(hover)
    assert report.result("floating").status == PASS and report.series["feet_down"].all()
    # Sliding the whole standing robot 0.5 cm per frame: both feet stand (slower than the stance speed)
    # and skate at 15 cm/s.
    sliding = standing(home_qpos, frames=60, fps=fps)
    sliding.root_pos[:, 0] += 0.005 * np.arange(60)
    report = check_trajectory(sliding)
    skate = report.result("foot_skating")
    assert skate.status == FAIL and report.series["standing"].all()
    assert skate.value == pytest.approx(15.0, rel=1e-3)


def _in_the_air(home_qpos: np.ndarray, ballistic: bool, first: int = 20, last: int = 49) -> RobotMotion:
    """90 frames at 30 fps of the home pose, off the floor over frames ``first``-``last`` (1 s): on the free
    fall at g that leaves the floor one frame before ``first`` and meets it one frame after ``last``, or held
    30 cm up."""
    motion = standing(home_qpos, frames=90, fps=30.0)
    span = (last - first + 2) / 30.0
    tau = (np.arange(first, last + 1) - first + 1) / 30.0
    motion.root_pos[first : last + 1, 2] += 0.5 * GRAVITY * tau * (span - tau) if ballistic else 0.3
    return motion


def test_a_ballistic_flight_is_not_floating_a_hover_is(home_qpos):
    flight = check_trajectory(_in_the_air(home_qpos, ballistic=True))
    off = frame_ranges(~(flight.series["floor_dist"] <= CheckThresholds().contact_band))
    assert len(off) == 1 and (off[0][1] - off[0][0] + 1) / 30.0 > 0.8  # well past the 0.5 s limit
    floating = flight.result("floating")
    assert floating.status == PASS and floating.value == 0.0 and floating.frames == []
    assert "on a ballistic arc" in floating.note
    hover = check_trajectory(_in_the_air(home_qpos, ballistic=False)).result("floating")
    assert hover.status == FAIL and hover.frames == [(20, 49)] and hover.value == pytest.approx(1.0)
    # The same arc at half of g is no free fall: mean error 0.5 g is at the tolerance, 0.6 g past it.
    slow = _in_the_air(home_qpos, ballistic=True)
    slow.root_pos[:, 2] = home_qpos[2] + 0.4 * (slow.root_pos[:, 2] - home_qpos[2])
    assert check_trajectory(slow).result("floating").status == FAIL


def test_a_real_held_out_jump_through_the_default_path_is_not_floating(motions_dir):
    """cmu_131_08 (held out): a standing jump 0.6 s in the air. Converted by the shipped checkpoint, it is
    off the floor longer than the 0.5 s limit on a ballistic arc and passes; its pelvis held at the
    flight's top instead fails."""
    jump = read_motion(motions_dir / "amass_like/cmu_131_08_poses.npz", fps=ft.MODEL_FPS)
    model, card = load_checkpoint(paths.DEFAULT_CHECKPOINT)
    out = retarget_clips(model, card, [jump], G1Kinematics())[0].motion
    report = check_trajectory(out)
    off = frame_ranges(~(report.series["floor_dist"] <= CheckThresholds().contact_band))
    a, b = max(off, key=lambda r: r[1] - r[0])
    assert (b - a + 1) / out.fps > CheckThresholds().max_flight_s
    assert report.result("floating").status == PASS
    held = replace(out, root_pos=out.root_pos.copy())
    held.root_pos[a : b + 1, 2] = out.root_pos[a : b + 1, 2].max()
    floating = check_trajectory(held).result("floating")
    assert floating.status == FAIL and floating.frames == [(a, b)]


def test_free_fall_error_and_ballistic_frames():
    t = np.arange(20) / 30.0
    fall = 1.0 + 2.0 * t - 0.5 * GRAVITY * t**2
    air = np.ones(20, bool)
    err = free_fall_error(fall, air, 30.0)
    assert np.isnan(err[[0, -1]]).all() and err[1:-1] == pytest.approx(0.0, abs=1e-9)
    assert free_fall_error(np.full(20, 1.0), air, 30.0)[1:-1] == pytest.approx(1.0)
    assert ballistic(fall, air, 30.0, 0.5).all() and not ballistic(np.full(20, 1.0), air, 30.0, 0.5).any()
    # A hold after half a second of fall: the frames a window away from the fall are not ballistic.
    held = np.concatenate([fall[:10], np.full(10, fall[9])])
    b = ballistic(held, air, 30.0, 0.5)
    assert b[:6].all() and not b[10:].any()


def _stand_then_lift(home_qpos: np.ndarray, lift: float) -> RobotMotion:
    """60 frames at 30 fps: standing with a slow 0.1 cm/frame slip (3 cm/s) for frames 0-29, then the feet
    rise by ``lift`` over 5 frames and move on at 2 cm per frame (60 cm/s)."""
    motion = standing(home_qpos, frames=60, fps=30.0)
    step = np.where(np.arange(60) <= 30, 0.001, 0.02)  # step t: from frame t - 1 to t
    motion.root_pos[:, 0] += np.concatenate([[0.0], np.cumsum(step[1:])])
    motion.root_pos[:, 2] += lift * np.clip((np.arange(60) - 29) / 5, 0.0, 1.0)
    return motion


def test_a_foot_that_stands_then_lifts_and_moves_skates_only_while_it_stands(home_qpos):
    # Lifted 1.5 cm (inside the 3 cm contact band): the feet still touch by height, but they move at 60 cm/s,
    # so they swing; skating is the standing part's 3 cm/s, and the swing that never clears the band is
    # its own finding.
    report = check_trajectory(_stand_then_lift(home_qpos, 0.015))
    stand = report.series["standing"]
    assert report.series["feet_down"][40:].all()  # touching by height and vertical speed
    assert stand[:30].all() and not stand[30:].any()
    skate = report.result("foot_skating")
    assert skate.status == PASS and skate.value == pytest.approx(3.0, abs=0.05)
    clearance = report.result("swing_clearance")
    assert clearance.status == FAIL and clearance.frames == [(30, 59)]
    assert clearance.value == pytest.approx(0.015, abs=0.002)
    assert report.stance_share == {"left": pytest.approx(30 / 60, abs=1 / 60), "right": pytest.approx(0.5, abs=1 / 60)}
    # Lifted 5 cm, the swing clears the band: the same skating, and no clearance finding.
    high = check_trajectory(_stand_then_lift(home_qpos, 0.05))
    assert high.result("foot_skating").value == pytest.approx(3.0, abs=0.05)
    assert high.result("swing_clearance").status == PASS


def _elbow_roll_for_depth(home_qpos: np.ndarray, depth: float) -> float:
    """The left shoulder roll (rad) at which MuJoCo's own collision puts the left elbow ``depth`` m into the
    torso (bisection; the overlap grows monotonically as the arm rolls in)."""
    from ikmr_cli.physics.sweep import collapsed_adjacent_pairs

    model = load_mj_model()
    data = mujoco.MjData(model)
    skip = collapsed_adjacent_pairs(model)

    def overlap(roll: float) -> float:
        data.qpos[:] = home_qpos
        data.qpos[7 + J["left_shoulder_pitch_joint"]] = -0.3
        data.qpos[7 + J["left_shoulder_roll_joint"]] = roll
        data.qpos[7 + J["left_elbow_joint"]] = 1.5
        mujoco.mj_forward(model, data)
        depths = [-c.dist for c in data.contact[: data.ncon]
                  if 0 not in (b := sorted(int(model.geom_bodyid[g]) for g in c.geom)) and tuple(b) not in skip]
        return max(depths, default=0.0)

    lo, hi = -0.1, -0.35  # no overlap, 3 cm
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if overlap(mid) < depth else (lo, mid)
    assert overlap(hi) == pytest.approx(depth, abs=1e-4)
    return hi


@pytest.mark.parametrize(("depth", "status"), [(0.005, PASS), (0.015, FAIL)])
def test_self_collision_tolerance_of_1cm(home_qpos, depth, status):
    motion = standing(home_qpos)
    motion.dof_pos[:, J["left_shoulder_pitch_joint"]] = -0.3
    motion.dof_pos[10:21, J["left_shoulder_roll_joint"]] = _elbow_roll_for_depth(home_qpos, depth)
    motion.dof_pos[:, J["left_elbow_joint"]] = 1.5
    selfc = check_trajectory(motion).result("self_collision")
    assert selfc.status == status
    assert selfc.frames == ([] if status == PASS else [(10, 20)])


def test_velocity_limit_and_discontinuity(home_qpos):
    motion = standing(home_qpos)
    motion.dof_pos[25:, J["left_knee_joint"]] += 0.9  # a 0.9 rad step in one frame at 30 fps
    report = check_trajectory(motion)
    jump = report.result("discontinuity")
    assert jump.status == FAIL and jump.frames == [(25, 25)]
    assert list(jump.details) == ["left_knee_joint"]
    vel = report.result("joint_velocity")
    # Central differences around the step: 0.45 rad per frame = 13.5 rad/s against the knee's 20 rad/s.
    assert vel.value == pytest.approx(13.5 / 20.0, rel=1e-6) and vel.status == PASS
    assert check_trajectory(motion, CheckThresholds(vel_scale=0.5)).result("joint_velocity").frames == [
        (24, 25)
    ]


def test_non_finite_and_non_unit_quaternions(home_qpos):
    motion = standing(home_qpos)
    motion.dof_pos[5, 3] = np.nan
    report = check_trajectory(motion)
    assert report.result("finite").frames == [(5, 5)]
    assert report.result("joint_torque").status == SKIP
    motion = standing(home_qpos)
    motion.root_quat[7:9] *= 1.1
    quat = check_trajectory(motion).result("root_quaternion")
    assert quat.status == FAIL and quat.frames == [(7, 8)]


def test_free_joint_velocity_from_finite_differences(home_qpos):
    motion = standing(home_qpos)
    yaw = 0.5 * np.arange(T) / motion.fps  # 0.5 rad/s about z
    motion.root_quat = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    motion.root_pos[:, 0] = 0.5 * 2.0 * (np.arange(T) / motion.fps) ** 2  # 2 m/s^2
    qvel, qacc = finite_difference_qvel_qacc(motion)
    assert qvel[:, 5] == pytest.approx(np.full(T, 0.5))  # body-frame yaw rate
    assert qvel[1:-1, 0] == pytest.approx(2.0 * np.arange(1, T - 1) / motion.fps)
    assert qacc[2:-2, 0] == pytest.approx(np.full(T - 4, 2.0))  # central differences, exact inside
    assert qacc[:, 3:] == pytest.approx(np.zeros((T, 32)), abs=1e-9)


def test_frame_ranges():
    mask = np.zeros(12, bool)
    mask[[0, 1, 5, 9, 10, 11]] = True
    assert frame_ranges(mask) == [(0, 1), (5, 5), (9, 11)]
    assert frame_ranges(np.zeros(3, bool)) == []


@pytest.fixture(scope="module")
def teacher_walk(motions_dir) -> RobotMotion:
    """The IK teacher's output for a real CMU walk at the model rate (30 fps)."""
    from ikmr_cli.human.resample import resample
    from ikmr_cli.io.readers import read_motion
    from ikmr_cli.teacher import retarget_ik

    return retarget_ik(resample(read_motion(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz"), 30.0))


def test_stance_on_a_real_walk(teacher_walk):
    """The teacher's walk skims the floor with its swing foot (inside the 3 cm band nearly throughout): each
    foot stands 55-70 % of the frames, both at once in a double support, and the standing feet hardly slide."""
    report = check_trajectory(teacher_walk)
    stand = report.series["standing"]
    assert (report.series["sole_height"] <= 0.03).mean() > 0.95  # height alone would call nearly all contact
    for side in ("left", "right"):
        assert 0.55 <= report.stance_share[side] <= 0.70, report.stance_share
    assert 0.1 <= report.double_support_share <= 0.4
    assert len(frame_ranges(stand.all(axis=1))) >= 3  # a double support at every step
    assert (stand.any(axis=1)).all() or (~stand.any(axis=1)).sum() <= 2  # no flight in a walk
    assert report.result("foot_skating").value < 10.0
    # swing_clearance lists exactly the swings (of at least 0.1 s) that stay inside the band
    sole, clearance = report.series["sole_height"], report.result("swing_clearance")
    for k, side in enumerate(("left", "right")):
        swings = [(a, b) for a, b in frame_ranges(~stand[:, k]) if b - a + 1 >= 3]
        dragged = [(a, b) for a, b in swings if (sole[a : b + 1, k] <= 0.03).all()]
        assert clearance.details.get(f"{side} foot", {"frames": []})["frames"] == dragged
    data = report.to_dict()
    assert data["stance_share"] == report.stance_share and data["double_support_share"] > 0


def test_touching_feet_on_a_real_walk(teacher_walk):
    """A foot touches (the floor forces act on it) when its real sole is within the band, moving slowly
    up or down; the feet that stand are among those."""
    from ikmr_cli.robot.fk import G1Kinematics
    from ikmr_cli.robot.post import sole_heights

    report = check_trajectory(teacher_walk)
    sole = report.series["sole_height"]
    # Contact is judged on the real sole: the lowest sole point matches the torch FK of robot.post.
    assert sole.min(axis=1) == pytest.approx(
        sole_heights(teacher_walk, G1Kinematics(dtype=torch.float64)), abs=1e-6
    )
    down = report.series["feet_down"]
    assert (down == (sole <= 0.03) & (np.abs(np.gradient(sole, 1 / 30.0, axis=0)) <= 0.3)).all()
    assert not (report.series["standing"] & ~down).any()


def test_contact_point_of_a_foot_pivoting_on_its_toe_does_not_slide():
    # A 20 cm sole of 5 points, toe at x = 0 on the floor, heel rising 1 degree per frame about the toe:
    # its centroid moves back, but the touching point (the toe) stays put, so the track does not move.
    x = np.linspace(-0.2, 0.0, 5)
    angle = np.radians(np.arange(30))[:, None]
    points = np.stack([x * np.cos(angle), np.zeros((30, 5)), -x * np.sin(angle)], axis=-1)
    assert np.abs(np.diff(points.mean(axis=1)[:, 0])).max() > 1e-4
    track = contact_track(points)
    assert track[0] == pytest.approx([-0.1, 0.0])  # the flat sole's first contact: its centre
    assert np.abs(np.diff(track, axis=0)).max() < 1e-4  # < 0.3 cm/s: the touching points barely move
    # The same sole dragged 1 cm per frame: the track follows it.
    points[..., 0] += 0.01 * np.arange(30)[:, None]
    assert np.diff(contact_track(points)[:, 0]) == pytest.approx(np.full(29, 0.01), abs=1e-4)


def _mujoco_counts(motion: RobotMotion, th: CheckThresholds) -> tuple[set[int], set[int], np.ndarray]:
    """Straight from MuJoCo, frame by frame on the scene (no lowering, no sweep): frames with two robot
    geoms interpenetrating deeper than ``self_depth`` (MuJoCo's own parent/child and <exclude>
    filtering, plus the documented collapsed-adjacent pairs), frames with a geom deeper than
    ``ground_depth`` in the floor, and whether some geom is within ``contact_band`` of the floor."""
    from ikmr_cli.physics.sweep import collapsed_adjacent_pairs

    model = load_mj_model()
    data = mujoco.MjData(model)
    skip = collapsed_adjacent_pairs(model)
    floor = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
    robot = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and model.geom_contype[g]]
    selfs, ground, support = set(), set(), np.zeros(motion.num_frames, bool)
    for t in range(motion.num_frames):
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = motion.root_pos[t], motion.root_quat[t], motion.dof_pos[t]
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            b1, b2 = sorted(int(model.geom_bodyid[g]) for g in c.geom)
            if b1 == 0 and c.dist < -th.ground_depth:
                ground.add(t)
            elif b1 != 0 and c.dist < -th.self_depth and (b1, b2) not in skip:
                selfs.add(t)
        support[t] = any(mujoco.mj_geomDistance(model, data, f, g, th.contact_band + 0.01, None) <= th.contact_band
                         for f in floor for g in robot)
    return selfs, ground, support


def _frames(ranges: list[tuple[int, int]]) -> set[int]:
    return {t for a, b in ranges for t in range(a, b + 1)}


def test_self_collision_penetration_and_floating_agree_with_mujoco_contacts(teacher_walk):
    """The three checks count exactly the frames MuJoCo's own collision detection gives on the same
    trajectory: a real walk with the left arm driven into the torso (frames 5-15), the robot sunk 3 cm
    (frames 30-34) and lifted 30 cm for 0.8 s (frames 45-68)."""
    motion = replace(teacher_walk, root_pos=teacher_walk.root_pos.copy(), dof_pos=teacher_walk.dof_pos.copy())
    motion.dof_pos[5:16, J["left_shoulder_roll_joint"]] = -0.6
    motion.dof_pos[5:16, J["left_shoulder_yaw_joint"]] = 1.2
    motion.dof_pos[5:16, J["left_elbow_joint"]] = 1.8
    motion.root_pos[30:35, 2] -= 0.03
    motion.root_pos[45:69, 2] += 0.3
    th = CheckThresholds()
    report = check_trajectory(motion, th)
    selfs, ground, support = _mujoco_counts(motion, th)
    assert selfs and ground and not support[45:69].any()  # the test data has each problem
    assert _frames(report.result("self_collision").frames) == selfs
    assert _frames(report.result("ground_penetration").frames) == ground
    flights = [r for r in frame_ranges(~support) if (r[1] - r[0] + 1) / motion.fps > th.max_flight_s]
    assert report.result("floating").frames == flights
