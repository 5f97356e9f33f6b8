from __future__ import annotations

import numpy as np
import pytest
import torch
from pytorch_kinematics import transforms as tf
from scipy.spatial.transform import Rotation

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.human.skeleton import rest_joints, rest_offsets
from ikmr_cli.model import features as ft
from ikmr_cli.robot.g1 import load_spec
from ikmr_cli.robot.motion import RobotMotion

T = 90


def _clip(seed: int = 0) -> tuple[HumanMotion, RobotMotion]:
    """A turning, bobbing walk: human root and heading, and a G1 clip on the scaled human root."""
    rng = np.random.default_rng(seed)
    spec = load_spec()
    t = np.arange(T) / ft.MODEL_FPS
    yaw = 0.6 * np.sin(0.7 * t) + 3.0  # crosses +-pi: exercises unwrapping
    root = np.stack([np.cumsum(np.cos(yaw)) / 30, np.cumsum(np.sin(yaw)) / 30, 0.92 + 0.02 * np.sin(5 * t)], 1)
    tilt = Rotation.from_euler("xy", np.stack([0.1 * np.sin(2 * t), 0.05 * np.cos(3 * t)], 1))
    quats = np.tile([1.0, 0, 0, 0], (T, 22, 1))
    quats[:, 1:] = Rotation.from_rotvec(rng.normal(size=(T * 21, 3)) * 0.2).as_quat(scalar_first=True).reshape(T, 21, 4)
    offsets = rest_offsets("neutral")
    # the root rotation whose pelvis frame (built from hip and spine positions, ``canonical.pelvis_frame``)
    # is exactly yaw * tilt * SMPL_REST_TO_WORLD: the mean skeleton's hips sit ~1 deg off its symmetric frame
    own = Rotation.from_matrix(canonical._frame_axes(rest_joints(offsets)) @ canonical._rest_frame().T)
    quats[:, 0] = (Rotation.from_euler("z", yaw[:, None]) * tilt * SMPL_REST_TO_WORLD * own.inv()).as_quat(
        scalar_first=True)
    human = HumanMotion(fps=ft.MODEL_FPS, root_pos=root, quats=quats, offsets=offsets)
    u = np.sin(np.outer(t, rng.uniform(0.5, 3, 29)) + rng.uniform(0, 6, 29)) * 0.9
    robot = RobotMotion(fps=ft.MODEL_FPS, root_pos=root * ft.root_scale(offsets),
                        root_quat=(Rotation.from_euler("z", yaw[:, None]) * tilt).as_quat(scalar_first=True),
                        dof_pos=spec.lower + 0.5 * (u + 1) * (spec.upper - spec.lower))
    return human, robot


def test_feature_shapes_and_layout():
    human, robot = _clip()
    xa, yb = ft.human_features(human), ft.robot_features(robot, load_spec())
    assert xa.shape == (T, ft.HUMAN_DIM) == (T, 137) and xa.dtype == np.float32
    assert yb.shape == (T, ft.ROBOT_DIM) == (T, 40)
    assert np.abs(yb[:, ft.R_DOF]).max() <= 1.0
    # the human and robot roots share heading and tilt, so their heading-frame rates agree (scaled)
    np.testing.assert_allclose(yb[:, ft.R_YAW_RATE], xa[:, ft.H_YAW_RATE], atol=1e-4)
    unit = canonical.leg_length(human.offsets)  # human root velocities are in leg lengths per second
    np.testing.assert_allclose(yb[:, ft.R_VEL], xa[:, ft.H_VEL] * unit * ft.root_scale(human.offsets), atol=1e-4)


def test_robot_features_decode_round_trip():
    human, robot = _clip(1)
    spec = load_spec()
    back = ft.decode_robot(ft.robot_features(robot, spec), ft.human_inputs(human)[0], spec, smooth=0.0)
    np.testing.assert_allclose(back.dof_pos, robot.dof_pos, atol=2e-5)
    np.testing.assert_allclose(back.root_pos, robot.root_pos, atol=1e-4)
    ang = (Rotation.from_quat(back.root_quat, scalar_first=True).inv()
           * Rotation.from_quat(robot.root_quat, scalar_first=True)).magnitude()
    assert ang.max() < 1e-4


def test_decode_is_anchored_and_filters_root_noise():
    """Velocity noise cannot make the root drift away from the scaled source root."""
    human, robot = _clip(2)
    spec = load_spec()
    yb = ft.robot_features(robot, spec).astype(np.float64)
    yb[:, ft.R_VEL.start] += 0.5  # a 0.5 m/s forward bias: pure integration drifts 1.5 m in 3 s
    back = ft.decode_robot(yb, ft.human_inputs(human)[0], spec)
    err = np.linalg.norm(back.root_pos[:, :2] - robot.root_pos[:, :2], axis=1)
    assert err.max() <= 0.5 * ft.ANCHOR_TAU_S  # a transient below bias * tau, never growing with the clip
    assert err[-15:].max() < 0.02  # and the second-order anchor leaves no lasting offset from a constant bias


def test_decoded_joints_stay_inside_limits_for_extreme_features():
    human, _ = _clip()
    spec = load_spec()
    yb = np.random.default_rng(0).normal(size=(T, ft.ROBOT_DIM)) * 50
    out = ft.decode_robot(yb, ft.human_inputs(human)[0], spec)
    assert np.all(out.dof_pos >= spec.lower) and np.all(out.dof_pos <= spec.upper)


def test_wrong_rate_is_refused():
    human, _ = _clip()
    human.fps = 120.0
    with pytest.raises(ValueError, match="resample first"):
        ft.human_features(human)


def test_feature_norm_keeps_joint_channels():
    human, robot = _clip()
    norm = ft.FeatureNorm.fit([ft.human_features(human)], [ft.robot_features(robot, load_spec())])
    assert np.all(norm.mean_b[ft.R_DOF] == 0) and np.all(norm.std_b[ft.R_DOF] == 1)
    assert np.all(norm.std_a > 0)
    again = ft.FeatureNorm.from_dict(norm.to_dict())
    np.testing.assert_allclose(again.mean_a, norm.mean_a)


def test_decode_smoothing_removes_the_frame_rate_ripple():
    """A Nyquist-rate ripple on the joint channels (the transposed-convolution checkerboard) is removed by
    the decode's low-pass, while a slow joint motion passes nearly unchanged."""
    human, robot = _clip(3)
    spec = load_spec()
    yb = ft.robot_features(robot, spec)
    slow = ft.decode_robot(yb, ft.human_inputs(human)[0], spec, smooth=0.0).dof_pos
    ripple = yb.copy()
    ripple[:, ft.R_DOF] += 0.02 * (-1.0) ** np.arange(len(yb))[:, None]
    raw = ft.decode_robot(ripple, ft.human_inputs(human)[0], spec, smooth=0.0).dof_pos
    clean = ft.decode_robot(ripple, ft.human_inputs(human)[0], spec).dof_pos
    jerk = lambda q: np.abs(np.diff(q, 3, axis=0)).mean()  # noqa: E731
    assert jerk(clean) < 0.1 * jerk(raw)
    assert np.abs(clean - slow)[5:-5].max() < 0.05


def test_6d_rotations_decode_as_pytorch_kinematics_bit_for_bit():
    """The decode's compiled Gram-Schmidt gives ``rotation_6d_to_matrix``'s matrices to the last bit (network
    outputs' columns of a wider array, tiny and zero vectors with either sign of zero)."""
    rng = np.random.default_rng(4)
    for d6 in (rng.normal(size=(500, 40))[:, 30:36],
               rng.normal(size=(500, 6)) * rng.choice([0.0, -0.0, 1e-13, 1e-6, 1.0, 100.0], size=(500, 6))):
        want = tf.rotation_6d_to_matrix(torch.from_numpy(np.asarray(d6, dtype=np.float64))).numpy()
        assert ft._from_rot6d(d6).tobytes() == want.tobytes()


def test_joint_channels_are_numpys_products_bit_for_bit():
    """The compiled joint channels: the heading-frame positions and pelvis-frame bone directions that
    numpy's (21, 3) @ (3, 3) products give, a zero-length bone included. Bit for bit where OpenBLAS sums
    each product with fused multiply-adds, as the kernel does (on the development machine); another
    CPU's BLAS kernel may round the last bit differently, hence the tolerance of a few ulp."""
    human, _ = _clip(3)
    pos = canonical.joint_positions(human)
    pos[:5, 15] = pos[:5, 12]  # the head on the neck: a bone of no length
    unit = canonical.leg_length(human.offsets)
    pelvis = canonical.pelvis_frame(pos)
    heading_inv = ft._heading(pelvis, ft.HUMAN_FORWARD_AXIS)[1]
    rel = ((pos[:, 1:] - pos[:, :1]) @ heading_inv.transpose(0, 2, 1)) / unit
    bones = canonical.bone_directions(pos) @ pelvis
    out = np.full((T, ft.HUMAN_DIM), np.nan)
    ft._joint_channels(pos, heading_inv, pelvis, unit, canonical.PARENTS, out)
    joints = out[:, 6:ft.H_HEIGHT].reshape(T, 21, 6)
    np.testing.assert_allclose(joints[..., :3], rel, rtol=4e-16, atol=1e-15)
    np.testing.assert_allclose(joints[..., 3:], bones, rtol=4e-16, atol=1e-15)
    assert not joints[:5, 14, 3:].any()
