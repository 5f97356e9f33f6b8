"""Simulator-in-the-loop tracker: MuJoCo plays a G1 reference under PD control with a bounded pelvis assist.

The G1's own position actuators (assets/g1/scene.xml: kp/kv from the motor armature, forcerange = the
effort limits) track the reference joint angles, linearly interpolated to every physics substep, with
the reference joint velocity and the reference's inverse-dynamics torques (base wrench borne by the
feet on the floor) fed forward; contacts are on. A wrench on the pelvis (the inverse-dynamics residual
the feet cannot bear plus a PD toward the reference pelvis pose), clipped to
``TrackerConfig.max_force_bw`` times body weight and ``max_torque``, keeps the robot from falling. How hard that assist had to work is the
measure of how physically infeasible the reference is; the simulated joint trajectory is the
physically filtered target. ``Tracker`` is the interface another tracker (an RL policy on a GPU
simulator) implements; see docs/tracker.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Protocol

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import angular_velocity, body_poses, check_motion, linear_velocity


@dataclass(frozen=True)
class TrackerConfig:
    """Physics step and the pelvis assist: a PD toward the reference pelvis pose, norm-clipped."""

    max_dt: float = 0.005  # s: the physics step is 1 / (fps * substeps) <= this
    velocity_feedforward: bool = True  # feed the reference joint velocity through the actuators' kv
    inverse_dynamics: bool = True  # feed forward the reference's inverse dynamics (joints and assist)
    contact_height: float = 0.03  # m: a reference sole this close to the floor may carry load
    kp_pos: float = 3000.0  # N/m
    kd_pos: float = 300.0  # N s/m
    kp_rot: float = 300.0  # N m/rad
    kd_rot: float = 30.0  # N m s/rad
    max_force_bw: float = 1.5  # bound on |assist force| as a multiple of body weight (m g)
    max_torque: float = 150.0  # N m, bound on |assist torque|
    xml: str | None = None  # a G1 scene MJCF with the project's joint names (None: assets/g1/scene.xml)


@dataclass(frozen=True)
class TrackStats:
    """One clip's tracking summary: what curation thresholds are applied to."""

    frames: int
    fps: float
    mean_force_bw: float  # mean |assist force| / body weight
    peak_force_bw: float  # largest per-frame |assist force| / body weight
    mean_torque: float  # N m
    peak_torque: float  # N m
    mean_joint_err: float  # rad, mean over frames and joints of |q_sim - q_ref|
    peak_joint_err: float  # rad, largest per-frame mean joint error
    mean_body_err: float  # m, mean over frames and key bodies of the position error
    peak_body_err: float  # m, largest per-frame mean key-body error
    realtime_factor: float  # simulated seconds per wall second

    def to_dict(self) -> dict:
        return {k: round(v, 6) if isinstance(v, float) else v for k, v in asdict(self).items()}


@dataclass
class TrackResult:
    """The simulated trajectory (sampled at the reference fps) and per-frame assist and errors."""

    motion: RobotMotion
    body_weight: float  # N
    assist_force: np.ndarray  # (T,) N, mean |force| over the substeps from frame t to t+1
    assist_torque: np.ndarray  # (T,) N m, same
    joint_err: np.ndarray  # (T,) rad, mean |q_sim - q_ref| over the 29 joints
    body_err: np.ndarray  # (T,) m, mean key-body position error
    wall_seconds: float
    peak_step_force: float = 0.0  # N, the largest |force| applied in any substep
    peak_step_torque: float = 0.0  # N m
    key_bodies: tuple[str, ...] = field(default=())

    @property
    def assist_force_bw(self) -> np.ndarray:
        """(T,) assist force as a fraction of body weight."""
        return self.assist_force / self.body_weight

    def stats(self) -> TrackStats:
        seconds = self.motion.num_frames / self.motion.fps
        return TrackStats(
            frames=self.motion.num_frames,
            fps=float(self.motion.fps),
            mean_force_bw=float(self.assist_force_bw.mean()),
            peak_force_bw=float(self.assist_force_bw.max()),
            mean_torque=float(self.assist_torque.mean()),
            peak_torque=float(self.assist_torque.max()),
            mean_joint_err=float(self.joint_err.mean()),
            peak_joint_err=float(self.joint_err.max()),
            mean_body_err=float(self.body_err.mean()),
            peak_body_err=float(self.body_err.max()),
            realtime_factor=seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf,
        )


class Tracker(Protocol):
    """Anything that plays a reference in a simulator and reports the result (docs/tracker.md)."""

    def track(self, reference: RobotMotion) -> TrackResult: ...


def assist_wrench(
    feedforward: np.ndarray,
    pos_err: np.ndarray,
    vel_err: np.ndarray,
    rot_err: np.ndarray,
    ang_err: np.ndarray,
    cfg: TrackerConfig,
    weight: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis assist as free-joint generalised forces: world force (...,3) at the pelvis origin and
    pelvis-frame torque (...,3), each the feedforward (...,6) plus a PD term, clipped in norm to its
    bound. ``rot_err``/``ang_err`` are in the pelvis frame."""
    force = feedforward[..., :3] + cfg.kp_pos * pos_err + cfg.kd_pos * vel_err
    torque = feedforward[..., 3:] + cfg.kp_rot * rot_err + cfg.kd_rot * ang_err
    return _clip_norm(force, cfg.max_force_bw * weight), _clip_norm(torque, cfg.max_torque)


def _clip_norm(v: np.ndarray, bound: float) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, bound / np.maximum(norm, 1e-12))


@dataclass(frozen=True)
class _Plan:
    """Per-substep targets of one clip: actuator controls, assist feedforward, pelvis pose and velocity."""

    substeps: int
    ctrl: np.ndarray  # (N, 29)
    wrench: np.ndarray  # (N, 6) free-joint feedforward: world force, pelvis-frame torque
    pos: np.ndarray  # (N, 3)
    vel: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) wxyz
    ang_vel: np.ndarray  # (N, 3) world


# m: foot moments are solved for as forces at this lever arm, so the least-squares split between the
# feet prefers forces to moments (about the half-length of the G1 sole).
_MOMENT_ARM = 0.1


class MujocoTracker:
    """The CPU tracker: one MjModel/MjData, reused clip after clip."""

    def __init__(self, cfg: TrackerConfig = TrackerConfig()) -> None:
        self.cfg = cfg
        self.model = load_mj_model(cfg.xml, scene=True)
        self.data = mujoco.MjData(self.model)
        self.kin = G1Kinematics(cfg.xml)
        self.weight = float(mujoco.mj_getTotalmass(self.model) * np.linalg.norm(self.model.opt.gravity))
        m = self.model
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in DOF_ORDER]
        actuators = [
            int(np.flatnonzero((m.actuator_trnid[:, 0] == j) & (m.actuator_trntype == 0))[0]) for j in joints
        ]
        self._act = np.array(actuators)
        self._qadr = m.jnt_qposadr[joints]
        self._vadr = m.jnt_dofadr[joints]
        self._kp = m.actuator_gainprm[self._act, 0]
        self._kv_over_kp = -m.actuator_biasprm[self._act, 2] / self._kp
        # The feedforward rides on ctrl (ctrl = q_ref + kv/kp qd_ref + tau_ff/kp), so ctrl may leave the
        # joint range; the torque bound (forcerange) and the joint limits still hold.
        m.actuator_ctrllimited[self._act] = 0
        self._id_data = mujoco.MjData(m)
        spec = self.kin.spec
        self._soles = [
            (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, s.body), s) for s in spec.soles.values()
        ]
        self.key_bodies = tuple(self.kin.spec.key_bodies.values())
        self._key_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in self.key_bodies])
        self._key_idx = [self.kin.body_index(b) for b in self.key_bodies]

    def track(self, reference: RobotMotion) -> TrackResult:
        """Simulate ``reference`` from its first frame; see the module docstring."""
        check_motion(reference)
        if reference.num_frames < 2:
            raise ValueError(f"{reference.source or 'motion'}: tracking needs at least 2 frames")
        qvel = self._qvel(reference)
        plan = self._plan(reference, qvel)
        m, d = self.model, self.data
        m.opt.timestep = 1.0 / (reference.fps * plan.substeps)
        self._reset(reference, qvel[0])
        t_frames = reference.num_frames
        qpos = np.empty((t_frames, m.nq))
        key_pos = np.empty((t_frames, len(self._key_ids), 3))
        force = np.empty((len(plan.ctrl), 3))
        torque = np.empty_like(force)
        rot_err, ang_ref, inv = np.empty(3), np.empty(3), np.empty(4)
        start = time.perf_counter()
        for i in range(len(plan.ctrl)):
            if i % plan.substeps == 0:
                qpos[i // plan.substeps] = d.qpos
                key_pos[i // plan.substeps] = d.xpos[self._key_ids]
            mujoco.mju_subQuat(rot_err, plan.quat[i], d.qpos[3:7])
            mujoco.mju_negQuat(inv, d.qpos[3:7])
            mujoco.mju_rotVecQuat(ang_ref, plan.ang_vel[i], inv)
            force[i], torque[i] = assist_wrench(
                plan.wrench[i],
                plan.pos[i] - d.qpos[:3],
                plan.vel[i] - d.qvel[:3],
                rot_err,
                ang_ref - d.qvel[3:6],
                self.cfg,
                self.weight,
            )
            d.qfrc_applied[:3], d.qfrc_applied[3:6] = force[i], torque[i]
            d.ctrl[self._act] = plan.ctrl[i]
            mujoco.mj_step(m, d)
        wall = time.perf_counter() - start
        if not np.isfinite(qpos).all():
            raise RuntimeError(f"{reference.source or 'motion'}: the simulation diverged")
        ref_pos, _ = body_poses(reference, self.kin)
        force_n = np.linalg.norm(force, axis=-1).reshape(t_frames, plan.substeps)
        torque_n = np.linalg.norm(torque, axis=-1).reshape(t_frames, plan.substeps)
        dof = qpos[:, 7:][:, self._qadr - 7]
        motion = RobotMotion(reference.fps, qpos[:, :3].copy(), qpos[:, 3:7].copy(), dof, reference.source)
        return TrackResult(
            motion=motion,
            body_weight=self.weight,
            assist_force=force_n.mean(axis=1),
            assist_torque=torque_n.mean(axis=1),
            joint_err=np.abs(dof - reference.dof_pos).mean(axis=1),
            body_err=np.linalg.norm(key_pos - ref_pos[:, self._key_idx], axis=-1).mean(axis=1),
            wall_seconds=wall,
            peak_step_force=float(force_n.max()),
            peak_step_torque=float(torque_n.max()),
            key_bodies=self.key_bodies,
        )

    def _reset(self, reference: RobotMotion, qvel0: np.ndarray) -> None:
        """Put the robot at the reference's first frame with its velocities."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._qpos(reference)[0]
        d.qvel[:] = qvel0
        mujoco.mj_forward(m, d)

    def _qpos(self, ref: RobotMotion) -> np.ndarray:
        """(T, nq) MuJoCo qpos of the reference."""
        qpos = np.empty((ref.num_frames, self.model.nq))
        qpos[:, :3], qpos[:, 3:7], qpos[:, self._qadr] = ref.root_pos, ref.root_quat, ref.dof_pos
        return qpos

    def _qvel(self, ref: RobotMotion) -> np.ndarray:
        """(T, nv) MuJoCo qvel of the reference: world linear, body-frame angular root velocity."""
        qvel = np.empty((ref.num_frames, self.model.nv))
        qvel[:, :3] = linear_velocity(ref.root_pos, ref.fps)
        rot = Rotation.from_quat(ref.root_quat, scalar_first=True)
        qvel[:, 3:6] = rot.inv().apply(angular_velocity(ref.root_quat, ref.fps))
        qvel[:, self._vadr] = linear_velocity(ref.dof_pos, ref.fps)
        return qvel

    def _feedforward(self, qpos: np.ndarray, qvel: np.ndarray, qacc: np.ndarray) -> np.ndarray:
        """(T, nv) generalised forces that realise the reference accelerations, with the base wrench
        borne as far as possible by the reference's feet near the floor (least-squares foot wrenches, no
        foot pulling on the floor): joint rows are the joint torques, the free-joint rows the residual
        wrench the feet cannot bear (flight, a floating pelvis), left to the assist."""
        m, d = self.model, self._id_data
        tau = np.empty((len(qpos), m.nv))
        jacp, jacr = np.empty((3, m.nv)), np.empty((3, m.nv))
        flags = m.opt.disableflags
        m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            for t in range(len(qpos)):
                d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
                mujoco.mj_inverse(m, d)
                jac = []
                for body, sole in self._soles:
                    world = d.xpos[body] + sole.points @ d.xmat[body].reshape(3, 3).T
                    if (world[:, 2] - sole.radius).min() < self.cfg.contact_height:
                        mujoco.mj_jac(m, d, jacp, jacr, world.mean(axis=0), body)
                        jac.append(np.vstack([jacp, jacr * _MOMENT_ARM]))
                tau[t] = d.qfrc_inverse - _foot_load(jac, d.qfrc_inverse)
        finally:
            m.opt.disableflags = flags
        return tau

    def _plan(self, ref: RobotMotion, qvel: np.ndarray) -> _Plan:
        """Reference targets at every substep time (linear / slerp between frames, held after the last)."""
        substeps = math.ceil(1.0 / (ref.fps * self.cfg.max_dt) - 1e-9)
        t = ref.num_frames
        s = np.minimum(np.arange(1, t * substeps + 1) / substeps, t - 1)  # in frames
        lo = np.minimum(np.floor(s).astype(int), t - 2)
        w = (s - lo)[:, None]

        def lerp(x: np.ndarray) -> np.ndarray:
            return (1 - w) * x[lo] + w * x[lo + 1]

        ctrl = ref.dof_pos.copy()
        if self.cfg.velocity_feedforward:
            ctrl += self._kv_over_kp * qvel[:, self._vadr]
        wrench = np.zeros((t, 6))
        if self.cfg.inverse_dynamics:
            ff = self._feedforward(self._qpos(ref), qvel, linear_velocity(qvel, ref.fps))
            ctrl += ff[:, self._vadr] / self._kp
            wrench = ff[:, :6]
        slerp = Slerp(np.arange(t), Rotation.from_quat(ref.root_quat, scalar_first=True))
        return _Plan(
            substeps=substeps,
            ctrl=lerp(ctrl),
            wrench=lerp(wrench),
            pos=lerp(ref.root_pos),
            vel=lerp(qvel[:, :3]),
            quat=slerp(s).as_quat(scalar_first=True),
            ang_vel=lerp(angular_velocity(ref.root_quat, ref.fps)),
        )


def _foot_load(jac: list[np.ndarray], qfrc: np.ndarray) -> np.ndarray:
    """Generalised force (nv,) of the foot wrenches that best supply the free-joint rows of the inverse
    dynamics ``qfrc``, minimum norm; a foot whose solution pulls on the floor is dropped."""
    while jac:
        j = np.vstack(jac)  # (6k, nv): per foot 3 force rows, 3 moment rows scaled by _MOMENT_ARM
        f = np.linalg.lstsq(j[:, :6].T, qfrc[:6], rcond=None)[0]
        pulling = {i for i in range(len(jac)) if f[6 * i + 2] < 0}
        if not pulling:
            return j.T @ f
        jac = [x for i, x in enumerate(jac) if i not in pulling]
    return np.zeros_like(qfrc)


@lru_cache(maxsize=2)
def tracker_for(cfg: TrackerConfig) -> MujocoTracker:
    """This process's tracker for ``cfg`` (built once: compiling the model is the slow part)."""
    return MujocoTracker(cfg)


def track(reference: RobotMotion, cfg: TrackerConfig = TrackerConfig()) -> TrackResult:
    """Track one reference with the process's MuJoCo tracker for ``cfg``."""
    return tracker_for(cfg).track(reference)
