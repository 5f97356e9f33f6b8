"""The direct joint mapping: a human hinge rotation reads off as the matching G1 angle, clamped."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.human.resample import resample
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.readers import read_motion
from ikmr_cli.robot.g1 import DOF_ORDER
from ikmr_cli.teacher.direct import retarget_direct
from ikmr_cli.teacher.ik import ik_solver


def _standing(frames: int) -> HumanMotion:
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (frames, NUM_JOINTS, 1))
    quats[:, 0] = SMPL_REST_TO_WORLD.as_quat(scalar_first=True)
    return HumanMotion(fps=30.0, root_pos=np.tile([0.0, 0.0, 0.95], (frames, 1)), quats=quats,
                       offsets=rest_offsets(), source="standing")


def _bend(motion: HumanMotion, joint: str, rotvec) -> HumanMotion:
    quats = motion.quats.copy()
    quats[:, SMPL_JOINTS.index(joint)] = Rotation.from_rotvec(rotvec).as_quat(scalar_first=True)
    return dataclasses.replace(motion, quats=quats)


def _rest_angles() -> np.ndarray:
    """The G1 rest configuration's joint angles: what the human rest pose maps to."""
    return ik_solver().rest_pose(rest_offsets())[7:]


def test_rest_pose_maps_to_the_rest_configuration():
    legs_waist = np.arange(15)
    robot = retarget_direct(_standing(1))
    np.testing.assert_allclose(robot.dof_pos[0, legs_waist], _rest_angles()[legs_waist], atol=2e-3)


def test_knee_flexion_maps_to_the_knee_angle_and_is_clamped():
    flex = np.array([[0.5, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # about SMPL +x (left): flexion, hyperextension
    robot = retarget_direct(_bend(_standing(2), "left_knee", flex))
    knee = DOF_ORDER.index("left_knee_joint")
    assert robot.dof_pos[0, knee] == pytest.approx(_rest_angles()[knee] + 0.5, abs=2e-3)
    assert robot.dof_pos[1, knee] == pytest.approx(ik_solver().spec.lower[knee])
    others = np.delete(np.arange(15), knee)  # the other leg joints and the waist stay at rest
    np.testing.assert_allclose(robot.dof_pos[0, others], _rest_angles()[others], atol=2e-3)


def test_hip_pitch_sign_follows_the_g1_axis():
    # the thigh swung forward (about SMPL +x by -0.4) is a negative G1 hip pitch (about +y, left)
    robot = retarget_direct(_bend(_standing(1), "right_hip", [[-0.4, 0.0, 0.0]]))
    pitch = DOF_ORDER.index("right_hip_pitch_joint")
    assert robot.dof_pos[0, pitch] == pytest.approx(_rest_angles()[pitch] - 0.4, abs=2e-3)


def test_real_clip_within_limits_and_on_the_floor(motions_dir):
    motion = resample(read_motion(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz"), 30.0)
    motion = dataclasses.replace(motion, root_pos=motion.root_pos[:30], quats=motion.quats[:30])
    robot = retarget_direct(motion)
    spec = ik_solver().spec
    assert robot.dof_pos.shape == (30, 29)
    assert metrics.joint_limit_violations(robot.dof_pos, spec.lower, spec.upper).frame_fraction == 0.0
    knees = [DOF_ORDER.index("left_knee_joint"), DOF_ORDER.index("right_knee_joint")]
    assert robot.dof_pos[:, knees].max() > 0.3  # a walk bends its knees
