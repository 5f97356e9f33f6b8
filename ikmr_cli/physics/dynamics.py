"""What the floor can do for a G1 trajectory: inverse dynamics against sole-point contact forces.

``mj_inverse`` (constraints off) gives the generalised force a motion needs; its six free-joint rows are
the wrench the floating base would need from outside. The floor supplies it only through the sole points
that touch it, each with a force inside a friction pyramid (so the force points up and the centre of
pressure lies inside the hull of the touching points). The best such forces (non-negative least squares
on the pyramid edges) carry what they can, and among near-equal choices the ones that leave the motors the
least to do; what is left, the **residual**, is what no floor could supply.
Its size in body weights is the frame's infeasibility: moments count as forces at ``lever`` metres.
The same forces give the actuated joints' torques (what the motors must add), which is what
``joint_torque`` judges. ``physics.filter`` uses the same pyramids and residual as its constraints, so its
outputs are feasible by this measure.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from scipy.optimize import nnls
from scipy.spatial import ConvexHull

from ikmr_cli.robot.g1 import FOOT_BODIES, G1Spec


@dataclass(frozen=True)
class FloorModel:
    """How the floor may push: friction coefficient and the lever that turns residual moments into forces."""

    friction: float = 0.8  # rubber sole on a hard floor; MuJoCo's default geom friction is 1.0
    lever: float = 1.0  # m


def pyramid(friction: float) -> np.ndarray:
    """(3, 4) unit edges of the friction cone's inner pyramid (z up): forces are non-negative sums."""
    edges = np.array([[friction, 0, 1], [-friction, 0, 1], [0, friction, 1], [0, -friction, 1]], float).T
    return edges / np.linalg.norm(edges, axis=0)


SUPPORT_CORNERS = 6  # sole points per foot that carry floor forces


def _area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


@lru_cache(maxsize=8)
def _corners(points_xy: tuple[tuple[float, float], ...], keep: int) -> np.ndarray:
    xy = np.array(points_xy)
    ring = list(ConvexHull(xy).vertices)  # counter-clockwise
    while len(ring) > keep:  # drop the vertex whose removal loses the least area
        losses = [_area(xy[[ring[i - 1], ring[i], ring[(i + 1) % len(ring)]]]) for i in range(len(ring))]
        ring.pop(int(np.argmin(losses)))
    return np.sort(ring)


def support_points(spec: G1Spec, side: str) -> np.ndarray:
    """Indices of the sole points at the corners of a foot's support area seen from below (the hull of its
    sole reduced to ``SUPPORT_CORNERS`` vertices, losing the least area): forces inside it add nothing the
    corners cannot give, and few points keep the filter's programme small."""
    return _corners(tuple(map(tuple, np.round(spec.soles[side].points[:, :2], 6))), SUPPORT_CORNERS)


def body_weight(model: mujoco.MjModel) -> float:
    """The robot's weight in newtons."""
    return float(mujoco.mj_getTotalmass(model) * np.linalg.norm(model.opt.gravity))


def point_jacobians(model: mujoco.MjModel, data: mujoco.MjData, points: np.ndarray, bodies: np.ndarray) -> np.ndarray:
    """(K, 3, nv) translational Jacobians of world points fixed to ``bodies`` (kinematics must be current)."""
    jac = np.zeros((len(points), 3, model.nv))
    for k, (p, b) in enumerate(zip(points, bodies, strict=True)):
        mujoco.mj_jac(model, data, jac[k], None, p, int(b))
    return jac


def force_basis(jac: np.ndarray, friction: float) -> np.ndarray:
    """(nv, 4K): the generalised force of a unit push along each pyramid edge at each point."""
    return np.einsum("kdv,de->vke", jac, pyramid(friction)).reshape(jac.shape[2], -1)


def wrench_scale(lever: float) -> np.ndarray:
    """Per-row weights of a base wrench (force N, moment N m) that count moments as forces at ``lever``."""
    return np.array([1.0, 1.0, 1.0, 1.0 / lever, 1.0 / lever, 1.0 / lever])


def residual_bw(residual: np.ndarray, weight: float, lever: float) -> np.ndarray:
    """Size of base residual wrenches (..., 6) in body weights (moments as forces at ``lever``)."""
    return np.linalg.norm(residual * wrench_scale(lever), axis=-1) / weight


RESIDUAL_PRIORITY = 1e6  # per (residual / body weight)^2, against 1 per (torque / effort limit)^2


def best_forces(basis: np.ndarray, qfrc: np.ndarray, dofs: np.ndarray, effort: np.ndarray, weight: float,
                lever: float) -> np.ndarray:
    """Non-negative edge coefficients (n,) for the generalised force ``qfrc`` (nv,): first the base wrench
    as closely as the floor can give it, then, among near-equal choices, the smallest actuated torques
    relative to their limits (the motors need not carry what the floor can). ``basis`` is (nv, n)."""
    if basis.shape[1] == 0:
        return np.zeros(0)
    s = wrench_scale(lever) * np.sqrt(RESIDUAL_PRIORITY) / weight
    A = np.vstack([basis[:6] * s[:, None], basis[dofs] / effort[:, None]])
    b = np.concatenate([qfrc[:6] * s, qfrc[dofs] / effort])
    return nnls(A, b, maxiter=50 * A.shape[1])[0]


@dataclass
class FloorDynamics:
    """Per frame: actuated torques with the floor's forces applied, and the residual."""

    torque: np.ndarray  # (T, 29) N m
    residual: np.ndarray  # (T, 6) free-joint residual (world force N, body-frame moment N m)
    residual_bw: np.ndarray  # (T,) body weights
    supported: np.ndarray  # (T,) bool, some sole point touching
    com_height: np.ndarray  # (T,) m, height of the whole-body centre of mass (MuJoCo's subtree centre of mass)


def floor_dynamics(
    model: mujoco.MjModel,
    spec: G1Spec,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    soles: list[np.ndarray],
    touching: list[np.ndarray],
    hinge_dofs: np.ndarray,
    floor: FloorModel = FloorModel(),
) -> FloorDynamics:
    """Inverse dynamics of every frame with the best floor forces at the touching sole points.

    ``soles``/``touching``: per foot (left, right), world sole points (T, K, 3) and which touch (T, K).
    ``model`` must have its constraints disabled (the floor enters only through these forces)."""
    data = mujoco.MjData(model)
    weight = body_weight(model)
    bodies = [model.body(b).id for b in FOOT_BODIES.values()]
    hull = [support_points(spec, side) for side in FOOT_BODIES]
    T = qpos.shape[0]
    torque, residual = np.zeros((T, len(hinge_dofs))), np.zeros((T, 6))
    supported, com = np.zeros(T, bool), np.empty(T)
    for t in range(T):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_inverse(model, data)
        com[t] = data.subtree_com[0, 2]
        qfrc = data.qfrc_inverse.copy()
        points, owners = [], []
        for k in range(2):
            idx = hull[k][touching[k][t, hull[k]]]
            points.append(soles[k][t, idx])
            owners += [bodies[k]] * len(idx)
        points = np.concatenate(points)
        if len(points):
            supported[t] = True
            basis = force_basis(point_jacobians(model, data, points, np.array(owners)), floor.friction)
            qfrc -= basis @ best_forces(basis, qfrc, hinge_dofs, spec.effort_limit, weight, floor.lever)
        residual[t] = qfrc[:6]
        torque[t] = qfrc[hinge_dofs]
    return FloorDynamics(torque, residual, residual_bw(residual, weight, floor.lever), supported, com)
