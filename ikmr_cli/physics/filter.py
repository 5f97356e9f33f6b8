"""Dynamics filter: the trajectory closest to a reference that the floor and the G1's motors can produce.

The approach of Yamane & Nakamura's dynamics filter. Frame by frame, from the filtered state (q, v), one
quadratic programme (daqp) chooses the generalised acceleration ``a``, the contact forces ``lam``
(non-negative weights on friction-pyramid edges at the sole corners touching the floor,
``physics.dynamics``) and a residual base wrench ``r``:

- track the reference: ``a`` toward ``a_ref + kp (q_ref - q) + kd (v_ref - v)`` (all 35 velocities; the
  base's horizontal position with a low stiffness, so that a base that lags catches up rather than falls);
- the floating base's equations of motion, ``M_b a + h_b = B_b lam + r``, with ``r`` heavily priced: the
  floor should supply everything. Its price falls as the base strays beyond ``yield_offset`` from the
  reference, so a motion the G1 cannot do is pulled back with a reported residual instead of falling;
- the touching corners rest on the floor (a velocity-level target: the next step removes half their height
  and all their vertical speed); sliding is bounded by the friction pyramids only;
- hard constraints: the actuated torques ``tau = M_j a + h_j - B_j lam`` within the effort limits, no sole
  corner below the floor after the step, the joints inside their ranges after the step.

Then ``v += dt a`` and ``q`` is integrated (semi-implicit Euler, exactly what a 3-point second difference
of the output gives back). Velocities of the reference come from ``robot.post``'s differences. The base
still further than ``max_base_offset`` from the reference is a lost clip (``FilterError``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import mujoco
import numpy as np
import qpsolvers

from ikmr_cli.errors import Failed
from ikmr_cli.physics.dynamics import (
    FloorModel,
    body_weight,
    force_basis,
    point_jacobians,
    residual_bw,
    support_points,
    wrench_scale,
)
from ikmr_cli.physics.sweep import finite_difference_qvel_qacc, hinge_dofs, motion_qpos
from ikmr_cli.robot.g1 import FOOT_BODIES, G1Spec, load_mj_model, load_spec
from ikmr_cli.robot.motion import RobotMotion


class FilterError(Failed, RuntimeError):
    """A trajectory the filter cannot follow (it fell, or the programme could not be solved)."""


@dataclass(frozen=True)
class FilterConfig:
    """Gains and weights of the dynamics filter (SI units)."""

    kp: float = 100.0  # 1/s^2: tracking stiffness (10 rad/s natural frequency)
    kd: float = 20.0  # 1/s: tracking damping (critical)
    kp_xy: float = 16.0  # 1/s^2: the base's horizontal stiffness, low: it catches up slowly rather than falls
    base_weight: float = 10.0  # tracking weight of the six base accelerations (joints: 1)
    residual_weight: float = 1e6  # per (residual / body weight)^2, against 1 per (rad/s^2)^2 of tracking
    yield_offset: float = 0.05  # m: beyond this base offset from the reference the residual gets cheaper...
    yield_power: float = 4.0  # ...as (yield_offset / offset)^power: pulled back with a reported residual, not lost
    contact_weight: float = 10.0  # per (m/s^2)^2 of a touching point's vertical acceleration off its target
    contact_height: float = 0.005  # m: sole points this low (or below the floor) push on it
    settle: float = 0.5  # fraction of a touching point's height removed per step
    penetration_tol: float = 0.002  # m: how far a sole corner may go below the floor
    force_weight: float = 1e-4  # per (edge force / body weight)^2: spreads the load
    torque_scale: float = 1.0  # fraction of each motor's effort limit allowed
    max_base_offset: float = 0.3  # m: the base further than this from the reference's is a lost clip
    max_base_turn: float = 0.6  # rad: the same for its orientation
    floor: FloorModel = FloorModel()


@dataclass
class FilterResult:
    """The filtered trajectory and what it took, per frame."""

    motion: RobotMotion
    residual_bw: np.ndarray  # (T,) body weights of base wrench the floor could not supply
    torque: np.ndarray  # (T, 29) N m
    limits_dropped: np.ndarray  # (T,) bool: the QP with hard torque limits had no solution (limits dropped)
    seconds: float

    def stats(self) -> dict:
        n = self.motion.num_frames
        return {
            "frames": n,
            "residual_bw_mean": float(self.residual_bw.mean()),
            "residual_bw_p95": float(np.percentile(self.residual_bw, 95)),
            "torque_limit_dropped_frames": int(self.limits_dropped.sum()),
            "frames_per_s": n / self.seconds if self.seconds > 0 else float("inf"),
        }


class DynamicsFilter:
    """One G1 model and its QP workspace; ``filter(reference)`` filters a trajectory."""

    def __init__(self, cfg: FilterConfig = FilterConfig(), xml: str | None = None) -> None:
        self.cfg = cfg
        self.spec: G1Spec = load_spec(xml)
        self.model = load_mj_model(xml, scene=False)
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        self.data = mujoco.MjData(self.model)
        self.dofs = hinge_dofs(self.model, self.spec)
        self.qadr = self.model.jnt_qposadr[[self.model.joint(n).id for n in self.spec.joint_names]]
        self.weight = body_weight(self.model)
        self.feet = [self.model.body(b).id for b in FOOT_BODIES.values()]
        corners = {side: support_points(self.spec, side) for side in FOOT_BODIES}
        self.sole = [(self.spec.soles[s].points[i], self.spec.soles[s].radius[i]) for s, i in corners.items()]
        self.effort = self.spec.effort_limit * cfg.torque_scale

    def _soles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World corner sole points of both feet, their bodies, and which are low enough (at most
        ``contact_height`` up, or below the floor) to push on it."""
        points, owners = [], []
        for b, (local, radius) in zip(self.feet, self.sole, strict=True):
            world = self.data.xpos[b] + local @ self.data.xmat[b].reshape(3, 3).T
            world[:, 2] -= radius
            points.append(world)
            owners += [b] * len(world)
        points = np.concatenate(points)
        return points, np.array(owners, int), points[:, 2] <= self.cfg.contact_height

    def _step(self, q: np.ndarray, v: np.ndarray, a_des: np.ndarray, dt: float, w_res: float):
        """One QP over x = [a (nv), lam / W, residual / W (6)] (W: body weight, for conditioning); returns
        (a, residual wrench, torques, whether the torque limits had to be dropped)."""
        cfg, m, d, nv, W = self.cfg, self.model, self.data, self.model.nv, self.weight
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, M)
        h = d.qfrc_bias.copy()
        points, owners, push = self._soles()
        jac = point_jacobians(m, d, points, owners)  # (K, 3, nv)
        B = force_basis(jac[push], cfg.floor.friction) * W  # (nv, nl): generalised force per unit lam / W
        nl = B.shape[1]
        n = nv + nl + 6
        A_eq = np.hstack([M[:6] / W, -B[:6] / W, -np.eye(6)])  # base equations of motion, residual as slack
        b_eq = -h[:6] / W
        # Least-squares rows: tracking, residual, touching points, force spread.
        w_track = np.ones(nv)
        w_track[:6] = np.sqrt(cfg.base_weight)
        rows = [np.hstack([np.diag(w_track), np.zeros((nv, n - nv))])]
        rhs = [w_track * a_des]
        s = np.sqrt(w_res) * wrench_scale(cfg.floor.lever)
        rows.append(np.hstack([np.zeros((6, nv + nl)), np.diag(s)]))
        rhs.append(np.zeros(6))
        if push.any():  # vertical only: sliding is friction's business (the pyramids bound it)
            jz = jac[push, 2, :]
            acc = (-cfg.settle * points[push, 2] / dt - jz @ v) / dt
            wc = np.sqrt(cfg.contact_weight)
            rows.append(wc * np.hstack([jz, np.zeros((len(jz), n - nv))]))
            rhs.append(wc * acc)
        rows.append(np.hstack([np.zeros((nl, nv)), np.sqrt(cfg.force_weight) * np.eye(nl), np.zeros((nl, 6))]))
        rhs.append(np.zeros(nl))
        A, b = np.vstack(rows), np.concatenate(rhs)
        P, c = A.T @ A + 1e-9 * np.eye(n), -A.T @ b
        # Torques within limits, |M_j a + h_j - B_j lam| <= effort (rows scaled by the limit).
        tj = np.hstack([M[self.dofs], -B[self.dofs], np.zeros((len(self.dofs), 6))]) / self.effort[:, None]
        hj = h[self.dofs] / self.effort
        G_tau, h_tau = np.vstack([tj, -tj]), np.concatenate([1.0 - hj, 1.0 + hj])
        # No sole corner below the floor after the step: z + dt vz + dt^2 Jz a >= -tolerance.
        jz = jac[:, 2, :]
        G_pen = np.hstack([-jz, np.zeros((len(jz), n - nv))])
        h_pen = (points[:, 2] + dt * (jz @ v) + cfg.penetration_tol) / dt**2
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        lb[nv : nv + nl] = 0.0
        qj, vj = q[self.qadr], v[self.dofs]
        lb[self.dofs] = (self.spec.lower - qj - dt * vj) / dt**2
        ub[self.dofs] = (self.spec.upper - qj - dt * vj) / dt**2
        x, dropped = None, False
        for G, hh in ((np.vstack([G_tau, G_pen]), np.concatenate([h_tau, h_pen])), (G_pen, h_pen), (None, None)):
            x = qpsolvers.solve_qp(P, c, G, hh, A_eq, b_eq, lb=lb, ub=ub, solver="daqp")
            if x is not None:
                break
            dropped = True
        if x is None:  # the joint bounds and the slack equation alone always have a solution
            raise FilterError("the dynamics filter's programme has no solution")
        a, lam = x[:nv], x[nv : nv + nl]
        qfrc = M @ a + h - B @ lam
        return a, qfrc[:6], qfrc[self.dofs], dropped

    def filter(self, reference: RobotMotion) -> FilterResult:
        """Filter a whole trajectory from its first frame's pose and velocity; raises FilterError when the
        filtered base strays too far from the reference's (the robot fell: what follows would be garbage)."""
        start = time.perf_counter()
        cfg, m = self.cfg, self.model
        dt = 1.0 / reference.fps
        q_ref = motion_qpos(m, self.spec, reference)
        v_ref, a_ref = finite_difference_qvel_qacc(reference)
        T, nv = q_ref.shape[0], m.nv
        out = np.zeros_like(q_ref)
        residual, torque, dropped = np.zeros((T, 6)), np.zeros((T, len(self.dofs))), np.zeros(T, bool)
        q, v = q_ref[0].copy(), v_ref[0].copy()
        err = np.zeros(nv)
        kp = np.full(nv, cfg.kp)
        kp[:2] = cfg.kp_xy
        for t in range(T):
            out[t] = q
            mujoco.mj_differentiatePos(m, err, 1.0, q, q_ref[t])
            off, turn = np.linalg.norm(err[:3]), np.linalg.norm(err[3:6])
            if off > cfg.max_base_offset or turn > cfg.max_base_turn:
                raise FilterError(
                    f"the dynamics filter lost the reference at frame {t} (base {off:.2f} m, {turn:.2f} rad "
                    "away): the G1 cannot follow this motion closely"
                )
            a_des = a_ref[t] + kp * err + cfg.kd * (v_ref[t] - v)
            give = min(1.0, cfg.yield_offset / max(off, 1e-9)) ** cfg.yield_power
            a, residual[t], torque[t], dropped[t] = self._step(q, v, a_des, dt, cfg.residual_weight * give)
            v = v + dt * a
            q = q.copy()
            mujoco.mj_integratePos(m, q, v, dt)
        quat = out[:, 3:7] / np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
        motion = replace(reference, root_pos=out[:, :3], root_quat=quat, dof_pos=out[:, self.qadr])
        return FilterResult(
            motion, residual_bw(residual, self.weight, cfg.floor.lever), torque, dropped,
            time.perf_counter() - start,
        )  # fmt: skip
