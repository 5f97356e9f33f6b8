"""Ground alignment, joint limits, finite-difference velocities and the native trajectory arrays."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from pytorch_kinematics import transforms as tf
from scipy.spatial.transform import Rotation

from ikmr_cli.robot import post
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import load_mj_model, load_spec
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import (
    angular_velocity,
    clamp_to_limits,
    ground_align,
    ground_aligned_arrays,
    linear_velocity,
    sole_heights,
    trajectory_arrays,
)

NATIVE_KEYS = {
    "fps",
    "joint_names",
    "dof_pos",
    "dof_vel",
    "root_pos",
    "root_quat",
    "root_lin_vel",
    "root_ang_vel",
    "body_names",
    "body_pos_w",
    "body_quat_w",
}


@pytest.fixture(scope="module")
def kin() -> G1Kinematics:
    return G1Kinematics(dtype=torch.float64)


def _swaying_clip(t: int = 90, fps: float = 30.0) -> RobotMotion:
    """A smooth clip: knees and hips bend, the pelvis pitches and bobs, arms swing (within limits)."""
    spec = load_spec()
    time = np.arange(t) / fps
    mid, amp = (spec.lower + spec.upper) / 2, (spec.upper - spec.lower) / 4
    phase = np.linspace(0.0, 2 * np.pi, 29, endpoint=False)
    dof_pos = mid + amp * np.sin(2 * np.pi * 0.5 * time[:, None] + phase)
    root_pos = np.stack([0.3 * time, 0.05 * np.sin(time), 0.75 + 0.05 * np.cos(3 * time)], axis=1)
    root_quat = Rotation.from_euler(
        "xyz", np.stack([0.1 * np.sin(time), 0.2 * np.sin(2 * time), time], 1)
    ).as_quat(scalar_first=True)
    return RobotMotion(fps=fps, root_pos=root_pos, root_quat=root_quat, dof_pos=dof_pos, source="synthetic")


def _mujoco_lowest_sole(motion: RobotMotion) -> float:
    """Lowest point of every foot collision capsule over the clip, computed by MuJoCo."""
    model = load_mj_model(scene=False)
    data = mujoco.MjData(model)
    geoms = [g for g in range(model.ngeom) if "foot" in model.geom(g).name]
    lowest = np.inf
    for p, q, d in zip(motion.root_pos, motion.root_quat, motion.dof_pos, strict=True):
        data.qpos[:] = np.concatenate([p, q, d])
        mujoco.mj_kinematics(model, data)
        for g in geoms:
            half = data.geom_xmat[g].reshape(3, 3)[2, 2] * model.geom_size[g, 1]
            lowest = min(lowest, data.geom_xpos[g, 2] - abs(half) - model.geom_size[g, 0])
    return lowest


def test_ground_align_puts_the_lowest_sole_point_on_the_floor(kin: G1Kinematics) -> None:
    motion = _swaying_clip()
    assert abs(_mujoco_lowest_sole(motion)) > 0.01
    aligned = ground_align(motion, kin)
    assert _mujoco_lowest_sole(aligned) == pytest.approx(0.0, abs=1e-9)
    assert sole_heights(aligned, kin).min() == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(aligned.root_pos[:, :2], motion.root_pos[:, :2])
    np.testing.assert_allclose(np.diff(aligned.root_pos[:, 2] - motion.root_pos[:, 2]), 0.0, atol=1e-12)


def test_ground_align_of_the_zero_pose_keeps_the_standing_height(kin: G1Kinematics, shared_dir: Path) -> None:
    """Standing straight, the pelvis sits at the fact sheet's 0.793 m (soles 1.1 mm above the floor)."""
    facts = json.loads((shared_dir / "robots" / "g1_29dof.json").read_text())
    motion = RobotMotion(
        30.0, np.array([[0.0, 0.0, 2.0]] * 3), np.array([[1.0, 0.0, 0.0, 0.0]] * 3), np.zeros((3, 29))
    )
    height = ground_align(motion, kin).root_pos[:, 2]
    np.testing.assert_allclose(height, facts["standing_pelvis_height_m"], atol=2e-3)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_one_fk_pass_matches_aligning_then_computing_the_arrays(dtype: torch.dtype) -> None:
    """The converter's single FK pass over several clips: each clip's ground alignment and arrays equal
    the two-pass result on that clip alone (no velocity crosses from one clip into the next)."""
    kin = G1Kinematics(dtype=dtype)
    sway = _swaying_clip(t=60)
    clips = [_swaying_clip(t=40), RobotMotion(30.0, sway.root_pos[:1] + 0.3, sway.root_quat[:1], sway.dof_pos[:1]),
             RobotMotion(30.0, sway.root_pos[20:] - [0.0, 0.0, 0.2], sway.root_quat[20:], sway.dof_pos[20:] * 0.5)]
    done = ground_aligned_arrays(clips, kin)
    assert len(done) == len(clips)
    for motion, (aligned, arrays) in zip(clips, done, strict=True):
        want_motion = ground_align(motion, kin)
        want = trajectory_arrays(want_motion, kin)
        tol = 1e-12 if dtype == torch.float64 else 1e-6
        np.testing.assert_allclose(aligned.root_pos, want_motion.root_pos, atol=tol)
        assert set(arrays) == set(want)
        atol = 1e-9 if dtype == torch.float64 else 2e-5
        for key in set(want) - {"joint_names", "body_names"}:
            assert arrays[key].shape == want[key].shape, key
            np.testing.assert_allclose(arrays[key], want[key], atol=atol, err_msg=key)
        assert sole_heights(aligned, kin).min() == pytest.approx(0.0, abs=atol)
    assert not done[1][1]["dof_vel"].any()  # a one-frame clip has no velocity
    assert ground_aligned_arrays([], kin) == []


def test_clips_aligned_together_share_a_rate(kin: G1Kinematics) -> None:
    with pytest.raises(ValueError, match="share one rate"):
        ground_aligned_arrays([_swaying_clip(t=10), _swaying_clip(t=10, fps=50.0)], kin)


def test_clamp_to_limits() -> None:
    spec = load_spec()
    dof_pos = np.stack([spec.lower - 0.5, spec.upper + 0.5, (spec.lower + spec.upper) / 2])
    motion = RobotMotion(30.0, np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), dof_pos)
    clamped = clamp_to_limits(motion, spec).dof_pos
    np.testing.assert_array_equal(clamped[0], spec.lower)
    np.testing.assert_array_equal(clamped[1], spec.upper)
    np.testing.assert_array_equal(clamped[2], dof_pos[2])


def test_finite_differences_are_exact_for_constant_velocities() -> None:
    fps, t = 50.0, 40
    time = np.arange(t) / fps
    joint_rate = np.linspace(-1.5, 1.5, 29)
    lin = np.array([0.4, -0.2, 0.1])
    omega = np.array([0.3, -0.8, 1.7])  # rad/s, world frame
    start = Rotation.from_euler("xyz", [0.4, -0.3, 1.0])
    root_quat = (Rotation.from_rotvec(time[:, None] * omega) * start).as_quat(scalar_first=True)
    root_quat[::3] *= -1.0  # the sign of a quaternion is irrelevant
    np.testing.assert_allclose(linear_velocity(0.1 + time[:, None] * joint_rate, fps), np.tile(joint_rate, (t, 1)),
                               atol=1e-9)
    np.testing.assert_allclose(linear_velocity(0.5 + time[:, None] * lin, fps), np.tile(lin, (t, 1)), atol=1e-9)
    np.testing.assert_allclose(angular_velocity(root_quat, fps), np.tile(omega, (t, 1)), atol=1e-9)
    motion = RobotMotion(fps, 0.5 + time[:, None] * lin, root_quat, 0.1 + time[:, None] * joint_rate)
    arrays = trajectory_arrays(motion, G1Kinematics(dtype=torch.float64))  # the root's are the pelvis body's
    np.testing.assert_allclose(arrays["dof_vel"], np.tile(joint_rate, (t, 1)), atol=1e-6)
    np.testing.assert_allclose(arrays["root_lin_vel"], np.tile(lin, (t, 1)), atol=1e-6)
    np.testing.assert_allclose(arrays["root_ang_vel"], np.tile(omega, (t, 1)), atol=1e-6)


def test_finite_differences_are_central() -> None:
    """x = t^2: central differences are exact inside (2t), one-sided at the ends."""
    fps = 10.0
    time = np.arange(5) / fps
    dof_vel = linear_velocity(np.tile(time[:, None] ** 2, (1, 29)), fps)[:, 0]
    np.testing.assert_allclose(dof_vel[1:-1], 2 * time[1:-1], atol=1e-12)
    np.testing.assert_allclose(dof_vel[[0, -1]], [0.1, 0.7], atol=1e-12)
    assert not angular_velocity(np.array([[1.0, 0, 0, 0]]), fps).any()  # one frame: no rotation


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_linear_velocity_is_numpys_differences_bit_for_bit(dtype) -> None:
    """The compiled differences give numpy's (x[next] - x[previous]) / span, in x's dtype then float64, for
    two clips end to end and rows of any shape."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(50, 7, 3)).astype(dtype)
    lengths, fps = [1, 49], 30.0
    nxt, prv, span = post._neighbours(lengths, fps)
    want = (x[nxt] - x[prv]) / span[:, None, None]
    got = linear_velocity(x, fps, lengths)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    assert linear_velocity(x[:, 0, 0], fps).shape == (50,)


def test_lowest_sole_is_the_quadratic_forms_matrix_product_bit_for_bit(kin: G1Kinematics) -> None:
    """The lowest sole point per frame is the feet's origin heights plus numpy's product of their pairwise
    quaternion products with the points' height rows (zero on the other foot's), less the radii."""
    rng = np.random.default_rng(5)
    frames, bodies = 40, len(kin.body_names)
    pos, quat = rng.normal(size=(frames, bodies, 3)).astype(np.float32), rng.normal(size=(frames, bodies, 4)).astype(np.float32)
    feet, height_rows, base, radius = post._sole_points(kin)
    q = quat[:, feet].astype(np.float64)
    pairs = (q[..., :, None] * q[..., None, :]).reshape(frames, -1)
    want = (pos[:, base, 2] + pairs @ height_rows - radius).min(axis=1)
    assert post._lowest_sole(pos, quat, kin).tobytes() == want.tobytes()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_angular_velocity_is_pytorch_kinematics_bit_for_bit(dtype) -> None:
    """The compiled relative rotations give what ``pytorch_kinematics.transforms`` gives on the same
    quaternions (unnormalised, either sign, still frames, two clips end to end), to the last bit."""
    rng = np.random.default_rng(3)
    quat = (rng.normal(size=(50, 7, 4)) * rng.choice([1e-3, 1.0, 30.0], size=(50, 7, 1))).astype(dtype)
    quat[10:14] = quat[10]  # no rotation between these frames
    lengths, fps = [20, 30], 30.0
    nxt, prv, span = (torch.from_numpy(a) for a in post._neighbours(lengths, fps))
    q = torch.from_numpy(quat)
    unit = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    rel = tf.quaternion_multiply(unit[nxt], tf.quaternion_invert(unit[prv]))
    want = (tf.quaternion_to_axis_angle(rel) / span.to(q).reshape(-1, 1, 1)).numpy()
    got = post._angular_velocity(quat, fps, lengths)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


def test_trajectory_arrays_hold_the_native_contract(kin: G1Kinematics) -> None:
    motion = _swaying_clip(t=20)
    arrays = trajectory_arrays(motion, kin)
    assert NATIVE_KEYS | {"body_lin_vel_w", "body_ang_vel_w"} == set(arrays)
    assert arrays["fps"].shape == () and float(arrays["fps"]) == 30.0
    assert arrays["joint_names"].dtype.kind == "U" and tuple(arrays["joint_names"]) == kin.spec.joint_names
    assert tuple(arrays["body_names"]) == kin.body_names
    assert arrays["body_pos_w"].shape == (20, 30, 3) and arrays["body_quat_w"].shape == (20, 30, 4)
    assert all(arrays[k].dtype == np.float32 for k in NATIVE_KEYS - {"fps", "joint_names", "body_names"})
    pelvis = kin.body_index("pelvis")
    np.testing.assert_allclose(arrays["body_pos_w"][:, pelvis], motion.root_pos, atol=1e-6)
    np.testing.assert_allclose(arrays["body_lin_vel_w"][:, pelvis], arrays["root_lin_vel"], atol=1e-5)
    np.testing.assert_allclose(arrays["body_ang_vel_w"][:, pelvis], arrays["root_ang_vel"], atol=1e-5)
    # The torso turns with the pelvis plus the waist: its angular velocity differs from the root's.
    torso = kin.body_index("torso_link")
    assert np.abs(arrays["body_ang_vel_w"][:, torso] - arrays["root_ang_vel"]).max() > 0.1


def test_bad_motion_is_rejected(kin: G1Kinematics) -> None:
    motion = _swaying_clip(t=5)
    motion.dof_pos[2, 3] = np.nan
    with pytest.raises(ValueError, match="synthetic: dof_pos holds NaN"):
        trajectory_arrays(motion, kin)
    short = RobotMotion(
        30.0, np.zeros((4, 3)), np.tile([1.0, 0, 0, 0], (4, 1)), np.zeros((4, 28)), "clip.npz"
    )
    with pytest.raises(ValueError, match="clip.npz: dof_pos has shape"):
        trajectory_arrays(short, kin)


def test_frame_by_frame_grounding_puts_stance_on_the_floor_and_keeps_flight() -> None:
    """With a contact band, a frame whose lowest sole is within the band lands on z = 0 (a single low frame
    no longer lifts the whole clip) and a frame higher than the band keeps its height above it."""
    kin = G1Kinematics()
    t = 30
    root = np.zeros((t, 3))
    root[:, 2] = 0.80
    root[10, 2] = 0.70  # one frame 10 cm low: per-clip grounding would lift every other frame by 10 cm
    root[20:25, 2] = 1.10  # a jump: 30 cm up for five frames
    motion = RobotMotion(fps=30.0, root_pos=root, root_quat=np.tile([1.0, 0, 0, 0], (t, 1)), dof_pos=np.zeros((t, 29)))
    raw = sole_heights(motion, kin)
    (per_frame, _), = ground_aligned_arrays([motion], kin, contact_band=0.05)
    (per_clip, _), = ground_aligned_arrays([motion], kin)
    grounded = sole_heights(per_frame, kin)
    stance = np.abs(root[:, 2] - 0.80) < 0.01
    np.testing.assert_allclose(grounded[stance], 0.0, atol=1e-6)
    np.testing.assert_allclose(grounded[10], 0.0, atol=1e-6)
    np.testing.assert_allclose(grounded[20:25], raw[20:25] - 0.05, atol=1e-6)
    assert grounded.min() > -1e-6
    assert sole_heights(per_clip, kin)[stance].min() > 0.09  # what the clip-wide minimum did
