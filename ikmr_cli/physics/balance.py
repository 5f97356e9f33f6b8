"""Balance a reference before the dynamics filter follows it: a horizontal shift of the base that brings
the centre of pressure the motion needs back inside the feet that touch the floor.

A kinematic retarget keeps the human's timing, not the G1's mass distribution, so in single support the
centre of pressure it needs often lies outside the stance sole (the robot would tip). The one-step filter
cannot plan ahead to fix that, so it would fall. This is the cart-table correction of biped walking
pattern generators: with the body as a point mass at height h, shifting it by d moves the centre of
pressure by ``d - (h / g) d''``. Where the needed centre of pressure ``p`` lies outside the support polygon,
``d`` is solved over the whole clip, per axis, from ``d - (h/g) d'' = clip(p) - p`` (a banded,
diagonally dominant system: the solution starts moving before the frames that need it).
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.linalg import solve_banded
from scipy.spatial import ConvexHull, QhullError

from ikmr_cli.physics.dynamics import body_weight


def centre_of_pressure(model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray, qacc: np.ndarray):
    """Per frame, where on the floor (x, y) the motion's whole base wrench would have to act, its
    vertical force (N) and the centre of mass (T, 3). ``model`` must have its constraints disabled."""
    data = mujoco.MjData(model)
    T = qpos.shape[0]
    cop, fz, com = np.zeros((T, 2)), np.zeros(T), np.zeros((T, 3))
    for t in range(T):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_inverse(model, data)
        force = data.qfrc_inverse[0:3]
        torque = data.xmat[1].reshape(3, 3) @ data.qfrc_inverse[3:6] + np.cross(qpos[t, :3], force)
        fz[t] = force[2]
        cop[t] = np.array([-torque[1], torque[0]]) / max(force[2], 1e-6)
        com[t] = data.subtree_com[1]
    return cop, fz, com


def _nearest_in_hull(p: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """The point of the convex hull of ``pts`` (K, 2) nearest to ``p`` (p itself when inside)."""
    try:
        ring = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):  # fewer than 3 points, or all on a line: the segment between them
        ring = pts[[np.argmin(pts @ (pts[-1] - pts[0])), np.argmax(pts @ (pts[-1] - pts[0]))]]
    a, b = ring, np.roll(ring, -1, axis=0)
    edge = b - a
    if len(ring) >= 3 and np.all(edge[:, 0] * (p[1] - a[:, 1]) - edge[:, 1] * (p[0] - a[:, 0]) >= 0):
        return p
    s = np.clip(np.einsum("ij,ij->i", p - a, edge) / np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-12), 0, 1)
    near = a + s[:, None] * edge
    return near[np.argmin(np.linalg.norm(near - p, axis=1))]


def balance_shift(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    touching_xy: list[np.ndarray],
    fps: float,
    margin: float = 0.01,
) -> np.ndarray:
    """(T, 2) horizontal base shift that keeps the needed centre of pressure inside the support polygon
    (``touching_xy``: per frame, the (K, 2) floor points in contact, shrunk by ``margin`` toward their
    centre; frames with none, or with less than a tenth of the weight on the floor, need no shift)."""
    cop, fz, com = centre_of_pressure(model, qpos, qvel, qacc)
    weight = body_weight(model)
    T = len(cop)
    want = np.zeros((T, 2))
    for t, pts in enumerate(touching_xy):
        if len(pts) == 0 or fz[t] < 0.1 * weight:
            continue
        centre = pts.mean(axis=0)
        direction = pts - centre
        shrunk = centre + direction * np.clip(1 - margin / np.maximum(np.linalg.norm(direction, axis=1), 1e-9), 0, 1)[:, None]
        want[t] = _nearest_in_hull(cop[t], shrunk) - cop[t]
    c = max(float(np.median(com[:, 2])), 0.3) / float(np.linalg.norm(model.opt.gravity)) * fps**2
    # (I + c L) d = want, L the second-difference matrix with free ends; banded form for solve_banded.
    ab = np.zeros((3, T))
    ab[0, 1:] = -c
    ab[2, :-1] = -c
    ab[1, :] = 1 + 2 * c
    ab[1, 0] = ab[1, -1] = 1 + c
    return solve_banded((1, 1), ab, want)
