"""Balance for a kinematic retarget: shift the body over the stance foot so the floor can carry it.

A retarget copies the human's sway, but the G1's sole is 7 cm wide and its mass sits differently, so in
single support the zero-moment point (ZMP) of the copied motion often lies beside the stance sole and no
floor force can produce that motion. The ZMP of the bodies as point masses m_i at their centres p_i is

    p_zmp = sum m_i ((g + z_i'') p_i - z_i p_i'') / sum m_i (g + z_i'')   (horizontal part),

with accelerations by finite differences. Shifting the body (not the feet) by d(t) moves it by about
``d - k d''`` (k = CoM height / g), so this module finds, per clip, the smallest smooth shift whose ZMP
change meets the way e(t) from the ZMP into the stance sole's safe box, by banded least squares:

    min sum_t w_t |(d - k d'')_t - e_t|^2 + smooth |d'|^2 + size |d|^2,

w_t = 1 on single-support frames and ``hold`` elsewhere (there e = 0: leave the ZMP where it is).
``(1 - k d^2/dt^2)`` amplifies the step rhythm, so centimetres of shift move the ZMP by several.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from pytorch_kinematics import transforms as tf
from scipy import sparse
from scipy.sparse.linalg import spsolve

from ikmr_cli.robot import g1
from ikmr_cli.robot.fk import G1Kinematics

GRAVITY = 9.81


@dataclass(frozen=True)
class BalanceConfig:
    """The ZMP's safe box in the stance foot's frame (m, ankle-roll link) and the solve's weights."""

    box_x: tuple[float, float] = (-0.035, 0.115)
    box_y: tuple[float, float] = (-0.018, 0.018)
    hold: float = 0.05  # weight of "leave the ZMP" on frames that are not single support
    smooth: float = 0.01  # per (m/s)^2 of shift velocity
    size: float = 0.1  # per m^2 of shift (0.02: key-body p95 to the teacher 10.3 cm, 0.1: 9.7)
    max_shift: float = 0.1  # m, per axis
    com_gain: float = 0.85  # CoM shift per unit root shift with the feet held


def _mass_model(kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Body masses (B,) and centres of mass in the body frames (B, 3), in the kinematics' body order (its
    body index is the MuJoCo body id - 1, as ``g1.mass_properties`` lists them)."""
    return g1.mass_properties(kin.spec.xml)


def _second_difference(n: int, dt: float) -> sparse.csr_matrix:
    """(n, n) second difference; the end rows copy their neighbours' (no acceleration invented at the ends)."""
    if n < 3:
        return sparse.csr_matrix((n, n))
    ones = np.ones(n)
    main, upper, lower = -2.0 * ones, ones[:-1].copy(), ones[:-1].copy()
    main[[0, -1]], upper[0], lower[-1] = 1.0, -2.0, -2.0
    far_up, far_down = np.zeros(n - 2), np.zeros(n - 2)
    far_up[0], far_down[-1] = 1.0, 1.0  # the end rows reach two columns in
    d2 = sparse.diags([far_down, lower, main, upper, far_up], [-2, -1, 0, 1, 2], shape=(n, n), format="csr")
    return d2 / dt**2


def _second_difference_of(x: np.ndarray, dt: float) -> np.ndarray:
    """``_second_difference(len(x), dt) @ x`` along the first axis, without the matrix."""
    if len(x) < 3:
        return np.zeros_like(x)
    acc = np.empty_like(x)
    acc[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / dt**2
    acc[0], acc[-1] = acc[1], acc[-2]
    return acc


def body_centres(pos: torch.Tensor, quat: torch.Tensor, kin: G1Kinematics) -> np.ndarray:
    """World centres of mass (N, B, 3) of every body from FK positions (N, B, 3) and wxyz quaternions."""
    ipos = kin.tensor(_mass_model(kin)[1])
    return (pos + tf.quaternion_apply(quat, ipos.expand_as(pos))).cpu().double().numpy()


def zmp(centres: np.ndarray, mass: np.ndarray, fps: float) -> np.ndarray:
    """ZMP (T, 2) of one clip's body centres (T, B, 3) as point masses ``mass`` (B,)."""
    acc = _second_difference_of(centres, 1.0 / fps)
    lift = mass * (GRAVITY + acc[..., 2])  # (T, B)
    num = (lift[..., None] * centres[..., :2] - (mass * centres[..., 2])[..., None] * acc[..., :2]).sum(1)
    return num / lift.sum(1, keepdims=True)


def zmp_error(p: np.ndarray, foot_pos: np.ndarray, foot_yaw: np.ndarray, stance: np.ndarray,
              cfg: BalanceConfig) -> tuple[np.ndarray, np.ndarray]:
    """Way (T, 2) from the ZMP p (T, 2) into the stance foot's safe box on single-support frames (0 on the
    others), and those frames (T,). ``foot_pos`` (T, 2, 2) and ``foot_yaw`` (T, 2): left/right foot frames."""
    single = stance.sum(1) == 1
    rows, side = np.arange(len(p)), np.argmax(stance, axis=1)
    c, s = np.cos(foot_yaw[rows, side]), np.sin(foot_yaw[rows, side])
    rel = p - foot_pos[rows, side]
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], c * rel[:, 1] - s * rel[:, 0]], axis=1)
    way = np.stack([np.clip(local[:, 0], *cfg.box_x), np.clip(local[:, 1], *cfg.box_y)], axis=1) - local
    world = np.stack([c * way[:, 0] - s * way[:, 1], s * way[:, 0] + c * way[:, 1]], axis=1)
    return np.where(single[:, None], world, 0.0), single


def balance_shift(error: np.ndarray, single: np.ndarray, height: float, fps: float,
                  cfg: BalanceConfig) -> np.ndarray:
    """Smooth shift (T, 2) whose ZMP change meets ``error`` on the ``single`` frames (module doc)."""
    n = len(error)
    if n < 3 or not single.any():
        return np.zeros_like(error)
    dt = 1.0 / fps
    a = sparse.identity(n, format="csr") - (height / GRAVITY) * _second_difference(n, dt)
    w = sparse.diags(np.where(single, 1.0, cfg.hold))
    d1 = sparse.diags([-1.0, 1.0], [0, 1], shape=(n - 1, n)) / dt
    lhs = (a.T @ w @ a + cfg.smooth * (d1.T @ d1) + cfg.size * sparse.identity(n)).tocsc()
    shift = np.stack([spsolve(lhs, a.T @ (w @ error[:, i])) for i in range(2)], axis=1)
    return np.clip(shift, -cfg.max_shift, cfg.max_shift)


def root_shifts(pos: torch.Tensor, quat: torch.Tensor, stance: np.ndarray, lengths: Sequence[int], fps: float,
                kin: G1Kinematics, cfg: BalanceConfig) -> np.ndarray:
    """Horizontal root shifts (N, 2) that balance clips (``lengths``) posed by FK (N, B, ...), stance (N, 2)."""
    mass = _mass_model(kin)[0]
    centres = body_centres(pos, quat, kin)
    feet = [kin.body_index(b) for b in g1.FOOT_BODIES.values()]
    foot_xy = pos[:, feet, :2].cpu().double().numpy()
    rot = tf.quaternion_to_matrix(quat[:, feet]).cpu().double().numpy()  # (N, 2, 3, 3)
    yaw = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    com_z = (centres[..., 2] * mass).sum(1) / mass.sum()
    out = np.zeros((len(centres), 2))
    start = 0
    for n in lengths:
        sl = slice(start, start + n)
        error, single = zmp_error(zmp(centres[sl], mass, fps), foot_xy[sl], yaw[sl], stance[sl], cfg)
        out[sl] = balance_shift(error, single, float(com_z[sl].mean()), fps, cfg) / cfg.com_gain
        start += n
    return out
