"""Balance for a kinematic retarget: shift the body over the stance foot so the floor can carry it.

A retarget copies the human's sway, but the G1's sole is 7 cm wide and its mass sits differently, so in
single support the zero-moment point (ZMP) of the copied motion often lies beside the stance sole and no
floor force can produce that motion. The ZMP of the bodies as point masses m_i at their centres p_i is

    p_zmp = sum m_i ((g + z_i'') p_i - z_i p_i'') / sum m_i (g + z_i'')   (horizontal part),

with accelerations by finite differences. Shifting the body (not the feet) by d(t) moves it by about
``d - k d''`` (k = CoM height / g), so this module finds, per clip, the smallest smooth shift whose ZMP
change meets the way e(t) from the ZMP into the stance sole's safe box, by banded least squares:

    min sum_t w_t |(d - k d'')_t - e_t|^2 + smooth |d'|^2 + size |d|^2,

w_t = 1 on single-support frames (the box is that sole's), ``double`` on double-support frames (the box
spans both soles) and ``hold`` elsewhere (there e = 0: leave the ZMP where it is).
``(1 - k d^2/dt^2)`` amplifies the step rhythm, so centimetres of shift move the ZMP by several.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from ikmr_cli.jit import JIT, fma
from ikmr_cli.robot import g1, kernels
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.flight import GRAVITY


@dataclass(frozen=True)
class BalanceConfig:
    """The ZMP's safe box in the stance foot's frame (m, ankle-roll link) and the solve's weights."""

    box_x: tuple[float, float] = (-0.035, 0.115)
    box_y: tuple[float, float] = (-0.018, 0.018)
    hold: float = 0.05  # weight of "leave the ZMP" on frames without support (a flight)
    smooth: float = 0.01  # per (m/s)^2 of shift velocity
    size: float = 0.2  # per m^2 of shift (held-out key-body p95 to the teacher: 0.1: 10.0 cm, 0.2: 9.8)
    max_shift: float = 0.1  # m, per axis
    double: float = 1.0  # weight of the double-support frames' ZMP error (the box over both feet); 0: left alone
    com_gain: float = 0.85  # CoM shift per unit root shift with the feet held


def _clips(lengths: int | Sequence[int]) -> np.ndarray:
    return np.atleast_1d(np.asarray(lengths, dtype=int))


def body_centres(pos: np.ndarray, rot: np.ndarray, kin: G1Kinematics) -> np.ndarray:
    """World centres of mass (N, B, 3) of every body from FK positions (N, B, 3) and rotation matrices
    (N, B, 3, 3)."""
    ipos = g1.mass_properties(kin.spec.xml)[1]  # body index = MuJoCo body id - 1
    return kernels.body_points(np.ascontiguousarray(pos, dtype=np.float64), np.ascontiguousarray(rot, dtype=np.float64),
                               ipos)


def zmp(centres: np.ndarray, mass: np.ndarray, fps: float, lengths: Sequence[int] | None = None) -> np.ndarray:
    """ZMP (T, 2) of body centres (T, B, 3) as point masses ``mass`` (B,): one clip, or clips of ``lengths``."""
    return kernels.zmp(np.ascontiguousarray(centres, dtype=np.float64), np.asarray(mass, dtype=np.float64),
                       float(fps), _clips(len(centres) if lengths is None else lengths).astype(np.int64), GRAVITY)


def zmp_error(p: np.ndarray, foot_pos: np.ndarray, foot_yaw: np.ndarray, stance: np.ndarray,
              cfg: BalanceConfig) -> tuple[np.ndarray, np.ndarray]:
    """Way (T, 2) from the ZMP p (T, 2) into the support (0 where there is none), and each frame's weight
    (T,): 1 on one foot, ``cfg.double`` on both, 0 without support. On one foot the support is that foot's
    safe box; on both the box spanning both feet in their mean heading (the hull of two parallel soles;
    lenient for staggered ones). ``foot_pos`` (T, 2, 2) and ``foot_yaw`` (T, 2): left/right foot frames."""
    box = np.array([cfg.box_x[0], cfg.box_y[0], cfg.box_x[1], cfg.box_y[1]], dtype=np.float64)
    return kernels.zmp_way(np.ascontiguousarray(p, dtype=np.float64), np.ascontiguousarray(foot_pos, dtype=np.float64),
                           np.ascontiguousarray(foot_yaw, dtype=np.float64), np.ascontiguousarray(stance, dtype=bool),
                           box, float(cfg.double))


def balance_shift(error: np.ndarray, weight: np.ndarray, height: float | np.ndarray, fps: float,
                  cfg: BalanceConfig, lengths: Sequence[int] | None = None) -> np.ndarray:
    """Smooth shift (T, 2) whose ZMP change meets ``error`` where ``weight`` (T,) is positive, by that weight
    (``hold`` elsewhere; module doc): one clip, or clips of ``lengths`` (``height`` per frame or one). The
    system is pentadiagonal and block-diagonal by clip: it is formed for all clips at once and solved clip by
    clip (banded Cholesky, ``_solve_clips``), so a clip's shift never depends on the clips beside it."""
    lengths = _clips(len(error) if lengths is None else lengths).astype(np.int64)
    n = len(error)
    weight = np.asarray(weight, dtype=np.float64)
    bands, rhs = kernels.balance_bands(np.ascontiguousarray(error, dtype=np.float64), weight,
                                       np.ascontiguousarray(np.broadcast_to(np.asarray(height, dtype=np.float64), (n,))),
                                       lengths, float(fps), GRAVITY, cfg.hold, cfg.smooth, cfg.size)
    shift = _solve_clips(bands, rhs, weight, lengths)
    if not np.isfinite(shift).all():
        raise np.linalg.LinAlgError("the balance system of a clip is not positive definite")
    return np.clip(shift, -cfg.max_shift, cfg.max_shift)


@njit(**JIT)
def _solve_clips(bands: np.ndarray, rhs: np.ndarray, weight: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Each clip's solution (N, C) of its symmetric positive definite band system (lower bands (K + 1, N):
    ``bands[k, j]`` = ``lhs[j + k, j]``; right-hand sides ``rhs`` (N, C)), zero on clips without a positive
    ``weight``; NaN where a pivot is not positive. LAPACK's ``pbsv`` as scipy's OpenBLAS runs it, operation
    for operation: the columns scaled by the pivot's reciprocal and the trailing block updated by fused
    multiply-adds, then the two triangular solves (each dot product summed from zero by fused
    multiply-adds, each pivot divided by)."""
    out = np.zeros_like(rhs)
    low = bands.copy()
    kd = bands.shape[0] - 1
    start = 0
    for n in lengths:
        stop = start + n
        solve = False
        for j in range(start, stop):
            solve = solve or weight[j] > 0
        if solve:
            for j in range(start, stop):  # factor: low = L, column by column
                pivot = np.sqrt(low[0, j]) if low[0, j] > 0 else np.nan
                low[0, j] = pivot
                kn = min(kd, stop - 1 - j)
                scale = 1.0 / pivot
                for i in range(1, kn + 1):
                    low[i, j] *= scale
                for q in range(1, kn + 1):
                    x = low[q, j]
                    if x != 0.0:
                        for r in range(q, kn + 1):
                            low[r - q, j + q] = fma(-x, low[r, j], low[r - q, j + q])
            for c in range(rhs.shape[1]):
                for i in range(start, stop):  # L y = rhs
                    out[i, c] = rhs[i, c]
                for i in range(start, stop):
                    out[i, c] /= low[0, i]
                    y = -out[i, c]
                    for p in range(1, min(kd, stop - 1 - i) + 1):
                        out[i + p, c] = fma(y, low[p, i], out[i + p, c])
                for i in range(stop - 1, start - 1, -1):  # L^T x = y
                    kn = min(kd, stop - 1 - i)
                    if kn > 0:
                        dot = 0.0
                        for p in range(1, kn + 1):
                            dot = fma(low[p, i], out[i + p, c], dot)
                        out[i, c] -= dot
                    out[i, c] /= low[0, i]
        start = stop
    return out


def root_shifts(pos: np.ndarray, rot: np.ndarray, stance: np.ndarray, lengths: Sequence[int], fps: float,
                kin: G1Kinematics, cfg: BalanceConfig) -> np.ndarray:
    """Horizontal root shifts (N, 2) that balance clips (``lengths``) posed by FK positions (N, B, 3) and
    rotation matrices (N, B, 3, 3), stance (N, 2)."""
    mass = g1.mass_properties(kin.spec.xml)[0]
    pos, rot = (np.ascontiguousarray(x, dtype=np.float64) for x in (pos, rot))
    centres = body_centres(pos, rot, kin)
    feet = np.array([kin.body_index(b) for b in g1.FOOT_BODIES.values()], dtype=np.int64)
    lengths = _clips(lengths).astype(np.int64)
    foot_xy, yaw, height = kernels.support(pos, rot, centres, mass, feet, lengths)  # height: each clip's mean
    error, weight = zmp_error(zmp(centres, mass, fps, lengths), foot_xy, yaw, stance, cfg)
    return balance_shift(error, weight, height, fps, cfg, lengths) / cfg.com_gain
