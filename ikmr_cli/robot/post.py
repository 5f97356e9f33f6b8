"""Post-processing of a G1 clip: ground contact, joint limits, velocities, and the native arrays.

Velocities are central differences (one-sided at the two ends), in 1/s; angular velocities are world
frame, from the relative rotation between neighbouring frames (exact for a constant angular velocity).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import G1Spec
from ikmr_cli.robot.motion import RobotMotion


@dataclass(frozen=True)
class Velocities:
    """Finite-difference velocities of a clip (world frame for the root)."""

    dof_vel: np.ndarray  # (T, 29) rad/s
    root_lin_vel: np.ndarray  # (T, 3) m/s
    root_ang_vel: np.ndarray  # (T, 3) rad/s


def body_poses(motion: RobotMotion, kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T,B,3) and wxyz orientations (T,B,4) of every body, float64."""
    check_motion(motion)
    with torch.no_grad():
        pos, quat = kin.forward(
            kin.tensor(motion.root_pos), kin.tensor(motion.root_quat), kin.tensor(motion.dof_pos)
        )
    return pos.cpu().double().numpy(), quat.cpu().double().numpy()


def sole_heights(motion: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """Height (T,) of the lowest point of either foot's collision capsules in each frame."""
    pos, quat = body_poses(motion, kin)
    bodies, local, radius = [], [], []
    for sole in kin.spec.soles.values():
        bodies += [kin.body_index(sole.body)] * len(sole.points)
        local.append(sole.points)
        radius.append(sole.radius)
    pts = kin.points(
        torch.from_numpy(pos), torch.from_numpy(quat), bodies, torch.from_numpy(np.concatenate(local))
    )
    return (pts[..., 2].numpy() - np.concatenate(radius)).min(axis=-1)


def ground_align(motion: RobotMotion, kin: G1Kinematics) -> RobotMotion:
    """Shift the root height so that the lowest sole point over the whole clip lies on z = 0."""
    root_pos = motion.root_pos.astype(np.float64, copy=True)
    root_pos[:, 2] -= sole_heights(motion, kin).min()
    return replace(motion, root_pos=root_pos)


def clamp_to_limits(motion: RobotMotion, spec: G1Spec) -> RobotMotion:
    """Clip every joint angle into its MJCF range."""
    return replace(motion, dof_pos=np.clip(motion.dof_pos, spec.lower, spec.upper))


def linear_velocity(x: np.ndarray, fps: float) -> np.ndarray:
    """Time derivative (T,…) of samples x (T,…) at ``fps``: central inside, one-sided at the ends."""
    nxt, prv, span = _neighbours(len(x), fps)
    return (x[nxt] - x[prv]) / span.reshape((-1,) + (1,) * (x.ndim - 1))


def angular_velocity(quat: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T,…,3) of wxyz orientations (T,…,4), same stencil as
    ``linear_velocity``: rotation vector of q[t+1] q[t-1]^-1 over the time between them."""
    nxt, prv, span = _neighbours(len(quat), fps)
    flat = quat.reshape(len(quat), -1, 4)
    rot_next = Rotation.from_quat(flat[nxt].reshape(-1, 4), scalar_first=True)
    rot_prev = Rotation.from_quat(flat[prv].reshape(-1, 4), scalar_first=True)
    rotvec = (rot_next * rot_prev.inv()).as_rotvec().reshape(len(quat), -1, 3) / span[:, None, None]
    return rotvec.reshape(*quat.shape[:-1], 3)


def finite_difference_velocities(motion: RobotMotion) -> Velocities:
    """Joint, root linear and root angular (world) velocities of a clip."""
    check_motion(motion)
    return Velocities(
        dof_vel=linear_velocity(motion.dof_pos, motion.fps),
        root_lin_vel=linear_velocity(motion.root_pos, motion.fps),
        root_ang_vel=angular_velocity(motion.root_quat, motion.fps),
    )


def trajectory_arrays(
    motion: RobotMotion, kin: G1Kinematics, spec: G1Spec | None = None
) -> dict[str, np.ndarray]:
    """Every array of the native trajectory NPZ (DESIGN.md), plus body_lin_vel_w / body_ang_vel_w:
    float32 trajectories, float64 ``fps``, unicode name arrays."""
    spec = spec if spec is not None else kin.spec
    vel = finite_difference_velocities(motion)
    body_pos, body_quat = body_poses(motion, kin)
    arrays = {
        "dof_pos": motion.dof_pos,
        "dof_vel": vel.dof_vel,
        "root_pos": motion.root_pos,
        "root_quat": motion.root_quat,
        "root_lin_vel": vel.root_lin_vel,
        "root_ang_vel": vel.root_ang_vel,
        "body_pos_w": body_pos,
        "body_quat_w": body_quat,
        "body_lin_vel_w": linear_velocity(body_pos, motion.fps),
        "body_ang_vel_w": angular_velocity(body_quat, motion.fps),
    }
    return {
        "fps": np.array(motion.fps, dtype=np.float64),
        "joint_names": np.array(spec.joint_names, dtype=np.str_),
        "body_names": np.array(kin.body_names, dtype=np.str_),
        **{k: np.ascontiguousarray(v, dtype=np.float32) for k, v in arrays.items()},
    }


def check_motion(motion: RobotMotion) -> None:
    """Raise ValueError unless the clip's arrays have consistent shapes, finite values and fps > 0."""
    t = motion.dof_pos.shape[0] if motion.dof_pos.ndim == 2 else -1
    shapes = {"dof_pos": (t, 29), "root_pos": (t, 3), "root_quat": (t, 4)}
    for name, shape in shapes.items():
        arr = getattr(motion, name)
        if arr.shape != shape or t < 1:
            raise ValueError(
                f"{motion.source or 'motion'}: {name} has shape {arr.shape}, expected (T, {shape[1]})"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"{motion.source or 'motion'}: {name} holds NaN or Inf")
    if not (np.isfinite(motion.fps) and motion.fps > 0):
        raise ValueError(f"{motion.source or 'motion'}: fps {motion.fps} is not positive")


def _neighbours(t: int, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices after/before each frame and the time between them (central, one-sided at the ends;
    a single frame gets zero velocity)."""
    idx = np.arange(t)
    nxt, prv = np.minimum(idx + 1, t - 1), np.maximum(idx - 1, 0)
    span = np.maximum(nxt - prv, 1) / fps
    return nxt, prv, span
