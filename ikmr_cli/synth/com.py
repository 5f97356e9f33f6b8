"""Balance for the synthesiser's locomotion: a pelvis path the floor can carry.

With the feet planted, the floor pushes on the body only through the centre of pressure (COP) of
the loaded soles, so the body's horizontal motion must obey x'' = (z'' + g) / z (x - p) (the
zero-moment-point equation of a point mass at height z over a COP p, angular momentum ignored): while
the body is behind the stance foot it slows down, once past it it speeds up, in double support the
COP passes from the rear foot to the front one, and in flight (no load) x'' = 0. Given the planned
footprints, load shares and pelvis height, the path is the solution of that linear two-point
boundary value problem (a tridiagonal system over the whole padded clip), pinned to the planned path
at both ends. It is the path of the whole-body centre of mass; the pelvis follows it at the offset
the pose puts between them (a first pass with the pelvis as the centre of mass gives that pose).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from ikmr_cli.synth.pose import GRAVITY, J, ease

# Body segments as (from joint, to joint, mass fraction), after anthropometric tables (de Leva 1996,
# rounded): thighs, shanks, feet, the trunk (pelvis to neck), the head, upper arms, forearms, hands.
_SEGMENTS = [(f"{s}_{a}", f"{s}_{b}", m) for s in ("left", "right")
             for a, b, m in (("hip", "knee", 0.10), ("knee", "ankle", 0.045), ("ankle", "foot", 0.015),
                             ("shoulder", "elbow", 0.027), ("elbow", "wrist", 0.016), ("wrist", "wrist", 0.006))]
_SEGMENTS += [("pelvis", "neck", 0.45), ("head", "head", 0.08)]


def centre_of_mass(joints: np.ndarray) -> np.ndarray:
    """(T, 3) whole-body centre of mass from joint positions (T, 22, 3), segments at their midpoints."""
    total = sum(m for _, _, m in _SEGMENTS)
    return sum(m * 0.5 * (joints[:, J[a]] + joints[:, J[b]]) for a, b, m in _SEGMENTS) / total


def load_share(stance: np.ndarray, frac: np.ndarray, duty: np.ndarray, still: np.ndarray) -> np.ndarray:
    """How much of the weight a leg carries (0 .. 1, before normalising over the legs): ramps up over
    the initial double support of its stance and down over the final one; 1 while the person stands
    still (``still`` 0 walking .. 1 standing)."""
    q = np.clip(frac / np.maximum(duty, 1e-6), 0.0, 1.0)
    ramp = np.clip((duty - 0.5) / np.maximum(duty, 1e-6), 0.05, 0.5)
    share = np.where(stance, ease(q / ramp) * ease((1 - q) / ramp), 0.0)
    return np.maximum(share, still)


def centre_of_pressure(cops: list[np.ndarray], shares: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) COP of the loaded feet (each foot's COP weighted by its share) and the total share."""
    total = np.sum(shares, axis=0)
    p = sum(c * s[:, None] for c, s in zip(cops, shares, strict=True)) / np.maximum(total, 1e-9)[:, None]
    return p, total


def balanced_path(planned: np.ndarray, z: np.ndarray, cop: np.ndarray, loaded: np.ndarray,
                  fps: float) -> np.ndarray:
    """(T, 2) pelvis path over COP ``cop`` at heights ``z`` (T,), x'' = k (x - p) with k = (z'' + g) / z
    where ``loaded`` > 0 (0 in flight), pinned to ``planned`` at the first and last frame."""
    n = z.size
    if n < 3:
        return planned.copy()
    zdd = np.gradient(np.gradient(z, 1 / fps), 1 / fps)
    k = np.where(loaded > 1e-6, np.maximum(zdd + GRAVITY, 0.0) / np.maximum(z, 0.1), 0.0)
    f2 = fps * fps
    ab = np.zeros((3, n))
    ab[0, 1:], ab[1], ab[2, :-1] = f2, -2 * f2 - k, f2
    rhs = -k[:, None] * cop
    ab[1, 0], ab[0, 1], rhs[0] = 1.0, 0.0, planned[0]
    ab[1, -1], ab[2, -2], rhs[-1] = 1.0, 0.0, planned[-1]
    return solve_banded((1, 1), ab, rhs)
