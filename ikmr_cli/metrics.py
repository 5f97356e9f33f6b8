"""Every number the docs quote, defined once: pure functions on arrays (DESIGN.md "How results are measured").

Conventions: time runs along axis 0; ``fps`` is frames per second; positions are metres and angles
radians on input; each function's docstring states the unit of what it returns. The finite-difference
metrics (acceleration, jerk, MKJA, seam ratio) accept numpy arrays or torch tensors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Robot bodies the paper's robustness metrics (AKTE, MKJA) track: root, knees, ankles, wrists.
KEY_JOINT_BODIES: tuple[str, ...] = (
    "pelvis",
    "left_knee_link",
    "right_knee_link",
    "left_ankle_roll_link",
    "right_ankle_roll_link",
    "left_wrist_yaw_link",
    "right_wrist_yaw_link",
)


@dataclass(frozen=True)
class PositionErrorStats:
    """Per-body, per-frame Euclidean position error summarised in centimetres."""

    mean_cm: float
    p95_cm: float


@dataclass(frozen=True)
class LimitViolations:
    """Joint-limit violations: fraction of frames with any joint outside its range, worst excess (rad)."""

    frame_fraction: float
    worst_excess_rad: float


@dataclass(frozen=True)
class GroundPenetration:
    """Fraction of frames whose lowest point is below the floor by more than a tolerance; worst depth (cm)."""

    frame_fraction: float
    worst_depth_cm: float


def finite_difference(x, fps: float, order: int):
    """``order``-th forward difference along time times ``fps**order`` (units of x per s^order).

    Works on numpy arrays and torch tensors; the result has ``order`` fewer frames.
    """
    for _ in range(order):
        x = x[1:] - x[:-1]
    return x * float(fps) ** order


def key_body_error(pred: np.ndarray, target: np.ndarray) -> PositionErrorStats:
    """Key-body position error in cm: Euclidean distance per body and frame, its mean and 95th percentile.

    ``pred`` and ``target`` are (T, K, 3) in metres (e.g. robot key bodies against scaled human keypoints).
    """
    dist = np.linalg.norm(np.asarray(pred, float) - np.asarray(target, float), axis=-1) * 100.0
    return PositionErrorStats(mean_cm=float(dist.mean()), p95_cm=float(np.percentile(dist, 95)))


def limit_excess(dof_pos: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """How far each joint is outside its range (rad, >= 0), shape (T, J)."""
    q = np.asarray(dof_pos, float)
    return np.maximum(np.maximum(lower - q, q - upper), 0.0)


def joint_limit_violations(
    dof_pos: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 0.0
) -> LimitViolations:
    """Fraction of frames with any joint beyond its limit by more than ``tol`` rad; worst excess (rad)."""
    excess = limit_excess(dof_pos, lower, upper)
    return LimitViolations(
        frame_fraction=float((excess > tol).any(axis=1).mean()),
        worst_excess_rad=float(excess.max(initial=0.0)),
    )


def ground_penetration(lowest_z: np.ndarray, tol: float = 0.0) -> GroundPenetration:
    """From the lowest body point per frame (m, floor at z = 0): fraction of frames below ``-tol``; worst depth (cm)."""
    depth = np.maximum(-np.asarray(lowest_z, float), 0.0)
    return GroundPenetration(
        frame_fraction=float((depth > tol).mean()), worst_depth_cm=float(depth.max() * 100.0)
    )


def foot_contact(
    foot_height: np.ndarray, fps: float, height_thresh: float = 0.03, vz_thresh: float = 0.3
) -> np.ndarray:
    """Contact mask (T, F): foot point within ``height_thresh`` m of the floor and its vertical speed
    below ``vz_thresh`` m/s (so a foot passing the floor band on its way up or down is not in contact)."""
    h = np.asarray(foot_height, float)
    vz = np.abs(np.gradient(h, 1.0 / fps, axis=0)) if h.shape[0] > 1 else np.zeros_like(h)
    return (h <= height_thresh) & (vz <= vz_thresh)


def foot_sliding_speed(foot_xy: np.ndarray, contact: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed (m/s) of each foot between frames t and t+1 where it is in contact at both, else 0.

    ``foot_xy`` is (T, F, 2 or 3) (only x, y are used), ``contact`` (T, F); returns (T-1, F).
    """
    speed = np.linalg.norm(finite_difference(np.asarray(foot_xy, float)[..., :2], fps, 1), axis=-1)
    both = contact[1:] & contact[:-1]
    return np.where(both, speed, 0.0)


def foot_skating(foot_xy: np.ndarray, contact: np.ndarray, fps: float) -> float:
    """Foot skating in cm/s: mean horizontal foot speed over the (frame step, foot) pairs in contact.

    0.0 when a foot is never in contact. A foot moving 1 cm per frame in contact at 30 fps skates 30 cm/s.
    """
    both = contact[1:] & contact[:-1]
    if not both.any():
        return 0.0
    return float(foot_sliding_speed(foot_xy, contact, fps)[both].mean() * 100.0)


def mean_joint_acceleration(dof_pos, fps: float) -> float:
    """Mean absolute joint acceleration (rad/s^2): second differences times fps^2, averaged over joints and frames."""
    return float(abs(finite_difference(dof_pos, fps, 2)).mean())


def mean_joint_jerk(dof_pos, fps: float) -> float:
    """Mean absolute joint jerk (rad/s^3): third differences times fps^3, averaged over joints and frames."""
    return float(abs(finite_difference(dof_pos, fps, 3)).mean())


def akte(clean_pos, noisy_pos) -> float:
    """Absolute Keypoint Trajectory Error (m): mean Euclidean distance between the key-joint trajectories
    (T, K, 3) retargeted from clean and from noisy source motion (key joints: ``KEY_JOINT_BODIES``)."""
    diff = noisy_pos - clean_pos
    return float(((diff * diff).sum(-1) ** 0.5).mean())


def mkja(key_pos, fps: float) -> float:
    """Mean Key Joint Acceleration (m/s^2): mean norm of the linear acceleration of key joints (T, K, 3)."""
    acc = finite_difference(key_pos, fps, 2)
    return float(((acc * acc).sum(-1) ** 0.5).mean())


def seam_jerk_ratio(dof_pos, fps: float, seams: Sequence[int], overlap: int) -> float:
    """Jerk within ``overlap`` frames of a window seam divided by jerk elsewhere (dimensionless; 1.0 = seamless).

    ``seams`` are the frame indices where one window hands over to the next. Each third-difference sample
    spans frames t..t+3 and sits at t + 1.5; it is "near" a seam when within ``overlap`` frames of it.
    """
    jerk = abs(finite_difference(dof_pos, fps, 3))
    per_step = np.asarray(jerk.mean(-1) if jerk.ndim > 1 else jerk, dtype=float).reshape(-1)
    centre = np.arange(per_step.shape[0]) + 1.5
    if len(seams) == 0:
        raise ValueError("seam_jerk_ratio needs at least one seam index")
    near = (np.abs(centre[:, None] - np.asarray(seams, float)[None, :]) <= overlap).any(axis=1)
    if near.all() or not near.any():
        raise ValueError("seam_jerk_ratio needs frames both near and away from the seams")
    near_jerk, away_jerk = per_step[near].mean(), per_step[~near].mean()
    if away_jerk == 0:
        return 1.0 if near_jerk == 0 else float("inf")
    return float(near_jerk / away_jerk)


def throughput(frames: int, seconds: float) -> float:
    """Throughput in frames per second of wall time."""
    if seconds <= 0:
        raise ValueError(f"throughput needs a positive duration, got {seconds} s")
    return frames / seconds
