"""The IK teacher on real clips: limits, accuracy, sides, ground, facing away, arms clear of the body."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.human.resample import resample
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.readers import read_motion
from ikmr_cli.robot.g1 import ARM_GEOMS, BODY_GEOMS
from ikmr_cli.robot.post import body_poses, sole_heights
from ikmr_cli.teacher.ik import (
    IKConfig,
    ik_kinematics,
    ik_settings,
    ik_solver,
    ik_targets,
    planted_feet,
    retarget_ik,
)
from ikmr_cli.teacher.scaling import KEY_LINKS, KEY_NAMES

FRAMES = 40


def _short(motion: HumanMotion, start: int = 0) -> HumanMotion:
    sl = slice(start, start + FRAMES)
    return dataclasses.replace(motion, root_pos=motion.root_pos[sl], quats=motion.quats[sl])


@pytest.fixture(scope="module")
def walk(motions_dir) -> HumanMotion:
    return _short(resample(read_motion(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz"), 30.0))


@pytest.fixture(scope="module")
def walk_robot(walk):
    return retarget_ik(walk)


def _key_positions(robot) -> np.ndarray:
    kin = ik_kinematics()
    pos, _ = body_poses(robot, kin)
    return pos[:, [kin.body_index(b) for b in KEY_LINKS]]


def _key_error_cm(human: HumanMotion, robot) -> np.ndarray:
    """Per frame and key body (cm), the per-clip ground shift (a constant z) removed."""
    target, _ = ik_targets(human, ik_solver())
    key = _key_positions(robot)
    target = target + np.array([0.0, 0.0, np.median(key[:, 0, 2] - target[:, 0, 2])])
    return np.linalg.norm(key - target, axis=-1) * 100.0


def test_output_shape_rate_and_limits(walk, walk_robot):
    spec = ik_solver().spec
    assert walk_robot.fps == walk.fps and walk_robot.dof_pos.shape == (FRAMES, 29)
    np.testing.assert_allclose(np.linalg.norm(walk_robot.root_quat, axis=1), 1.0, atol=1e-9)
    assert metrics.joint_limit_violations(walk_robot.dof_pos, spec.lower, spec.upper).frame_fraction == 0.0
    speed = np.abs(np.diff(walk_robot.dof_pos, axis=0)) * walk.fps
    assert (speed <= spec.vel_limit + 1e-6).all()


def test_key_bodies_track_the_scaled_human(walk, walk_robot):
    err = _key_error_cm(walk, walk_robot)
    assert err.mean() < 4.0 and np.percentile(err, 95) < 8.0


def test_left_and_right_are_not_swapped(walk, walk_robot):
    target, _ = ik_targets(walk, ik_solver())
    key = _key_positions(walk_robot)
    for part in ("wrist", "ankle", "elbow"):
        left, right = KEY_NAMES.index(f"left_{part}"), KEY_NAMES.index(f"right_{part}")
        human_side = target[:, left] - target[:, right]
        robot_side = key[:, left] - key[:, right]
        assert (np.einsum("ti,ti->t", human_side, robot_side) > 0).all()


def test_lowest_sole_is_on_the_floor(walk_robot):
    low = sole_heights(walk_robot, ik_kinematics())
    assert low.min() == pytest.approx(0.0, abs=1e-6)
    assert metrics.ground_penetration(low).worst_depth_cm <= 1.0


def test_planted_feet_lie_flat_on_the_floor(walk, walk_robot):
    """In most of the source's stance frames every sole point of the planted foot is within 1 cm of z = 0."""
    solver = ik_solver()
    target, _ = ik_targets(walk, solver)
    contact = planted_feet(target[:, [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")]], walk.fps)
    data = mujoco.MjData(solver.model)
    per_foot = len(solver.floor.radius) // 2  # FloorLimit lists the left sole's points, then the right's
    highest = np.empty((walk_robot.num_frames, 2))
    for t in range(walk_robot.num_frames):
        data.qpos[:] = np.concatenate([walk_robot.root_pos[t], walk_robot.root_quat[t], walk_robot.dof_pos[t]])
        mujoco.mj_kinematics(solver.model, data)
        _, height = solver.floor.heights(data)
        highest[t] = height.reshape(2, per_foot).max(axis=1)
    assert contact.sum() >= 10
    assert (highest[contact] <= 0.01).mean() >= 0.75


def test_planted_feet_do_not_skate_more_than_the_source(walk, walk_robot):
    target, _ = ik_targets(walk, ik_solver())
    ankles = [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")]

    def skating(p):
        h = p[..., 2] - p[..., 2].min(axis=0)
        return metrics.foot_skating(p, metrics.foot_contact(h, walk.fps), walk.fps)

    assert skating(_key_positions(walk_robot)[:, ankles]) <= skating(target[:, ankles]) + 1.0


def test_a_foot_shuffling_low_along_the_floor_steps_with_the_source(motions_dir):
    """cmu_131_08's left foot moves about 80 cm in its first second with its ankle within 1.5 cm of its standing
    height: a step between two stances, not one stance. Held at one place (the run's mean), the foot would
    be 30-40 cm from the source's at either end; the teacher's goes with it."""
    clip = resample(read_motion(motions_dir / "amass_like" / "cmu_131_08_poses.npz"), 30.0)
    clip = dataclasses.replace(clip, root_pos=clip.root_pos[:40], quats=clip.quats[:40])
    target, _ = ik_targets(clip, ik_solver())
    left = KEY_NAMES.index("left_ankle")
    ankles = target[:, [left, KEY_NAMES.index("right_ankle")]]
    planted = planted_feet(ankles, clip.fps)
    assert metrics.foot_contact(ankles[..., 2] - ankles[..., 2].min(axis=0), clip.fps)[:40, 0].all()  # low
    assert planted[:6, 0].all() and not planted[9:22, 0].any() and planted[25:40, 0].all()
    step = np.linalg.norm(target[30, left, :2] - target[0, left, :2])
    assert step > 0.7
    robot = _key_positions(retarget_ik(clip))[:, left]
    assert np.linalg.norm(robot[[0, 30], :2] - target[[0, 30], left, :2], axis=-1).max() < 0.06


def test_the_settings_key_follows_the_config():
    assert ik_settings() == ik_settings(IKConfig())
    assert ik_settings(IKConfig(max_iters=5)) != ik_settings()


def test_a_clip_starting_facing_away_converges_on_its_first_frame(walk):
    turn = Rotation.from_euler("z", np.pi)
    away = dataclasses.replace(walk, root_pos=turn.apply(walk.root_pos), quats=walk.quats.copy())
    away.quats[:, 0] = (turn * Rotation.from_quat(walk.quats[:, 0], scalar_first=True)).as_quat(scalar_first=True)
    err = _key_error_cm(away, retarget_ik(away))
    assert err[0].mean() < 4.0 and err.mean() < 4.0


def test_rest_relation_of_the_pelvis_is_the_smpl_frame_change():
    offsets = ik_solver().rest_offsets(rest_offsets())
    np.testing.assert_allclose(offsets[KEY_NAMES.index("pelvis")], SMPL_REST_TO_WORLD.as_matrix().T, atol=1e-3)


def _arms_through_the_torso() -> HumanMotion:
    """Standing, both upper arms swung down and across the body: the hands would pass through it."""
    frames = 20
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (frames, NUM_JOINTS, 1))
    quats[:, 0] = SMPL_REST_TO_WORLD.as_quat(scalar_first=True)
    angle = np.linspace(0.0, 1.0, frames)[:, None]
    for joint, sign in ((16, -1.0), (17, 1.0)):  # shoulders: about SMPL +z (forward)
        quats[:, joint] = Rotation.from_rotvec(sign * 2.0 * angle * np.array([0.0, 0.0, 1.0])).as_quat(scalar_first=True)
    for joint in (18, 19):  # elbows bent forward so the forearms cross in front of the chest
        quats[:, joint] = Rotation.from_rotvec(angle * np.array([0.0, -1.5 if joint == 18 else 1.5, 0.0])).as_quat(
            scalar_first=True)
    root = np.tile([0.0, 0.0, 0.95], (frames, 1))
    return HumanMotion(fps=30.0, root_pos=root, quats=quats, offsets=rest_offsets(), source="arms")


def _deepest_arm_penetration(robot) -> float:
    model = ik_solver().model
    data = mujoco.MjData(model)
    fromto = np.zeros(6)
    worst = 0.0
    for t in range(robot.num_frames):
        data.qpos[:] = np.concatenate([robot.root_pos[t], robot.root_quat[t], robot.dof_pos[t]])
        mujoco.mj_kinematics(model, data)
        for side in ARM_GEOMS.values():
            for a in side:
                for b in BODY_GEOMS:
                    worst = min(worst, mujoco.mj_geomDistance(model, data, model.geom(a).id, model.geom(b).id,
                                                              0.1, fromto))
    return -worst


def test_arms_stay_out_of_the_torso():
    motion = _arms_through_the_torso()
    assert _deepest_arm_penetration(retarget_ik(motion, IKConfig(collisions=False))) > 0.02  # the test can fail
    assert _deepest_arm_penetration(retarget_ik(motion)) < 0.005
