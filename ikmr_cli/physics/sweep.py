"""The MuJoCo passes over a G1 trajectory: contacts, foot soles, joint torques and floor residual per frame.

The per-frame work (kinematics, collision, inverse dynamics, foot Jacobians) runs in MuJoCo's C code on
one ``MjData`` per model; everything else is vectorised numpy over frames.

Torques. Velocities are the central differences of ``robot.post`` (one-sided at the ends; the free
joint's angular rate from the relative rotation of neighbouring frames), accelerations the same
difference of the velocities. ``physics.dynamics`` turns them into actuated torques with the floor's
best forces at the touching sole points (friction pyramids, so the centre of pressure stays inside the
sole) and into the residual base wrench that no floor force could supply. Frames with no sole touching
keep the full inverse-dynamics torques and their whole base wrench is residual (a hand support, as in a
cartwheel, is not given forces: an approximation documented in docs/validate.md).

Self-collision. MuJoCo already skips parent/child pairs and the MJCF's ``<exclude>`` pairs. Bodies that
are adjacent once geom-less links are collapsed (pelvis and torso through the waist yaw/roll links,
torso and upper arm through the shoulder pitch/roll links, elbow and wrist through the wrist roll link)
are skipped too: their capsules overlap by construction around the joint, so a contact there says nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.physics.dynamics import FloorModel, floor_dynamics
from ikmr_cli.robot.g1 import FOOT_BODIES, G1Spec
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import angular_velocity, linear_velocity

CONTACT_SET_TOL = 0.005  # m: the sole points this close to a foot's lowest one carry its contact


@dataclass(frozen=True)
class SelfContact:
    """One self-collision contact: frame, the two bodies (sorted names) and penetration depth (m, > 0)."""

    frame: int
    body1: str
    body2: str
    depth: float


@dataclass
class Sweep:
    """Per-frame quantities of one trajectory (T frames)."""

    dof_vel: np.ndarray  # (T, 29) rad/s, finite differences
    torque: np.ndarray  # (T, 29) N m, actuated joints, with the floor's best forces at the touching soles
    residual_bw: np.ndarray  # (T,) body weights of base wrench no floor force could supply
    floor_dist: np.ndarray  # (T,) m, signed distance of the lowest robot geom to the floor (< 0 inside)
    floor_body: list[str]  # (T,) body of that lowest geom
    support: np.ndarray  # (T,) bool, some robot geom within the contact band of the floor
    feet_down: np.ndarray  # (T, 2) bool, left/right foot in contact (metrics.foot_contact)
    sole_height: np.ndarray  # (T, 2) m, lowest sole point of the left and right foot
    contact_track: np.ndarray  # (T, 2, 2) m, path of each foot's contact point on the floor (x, y)
    com_height: np.ndarray  # (T,) m, height of the whole-body centre of mass
    self_contacts: list[SelfContact]


def motion_qpos(model: mujoco.MjModel, spec: G1Spec, motion: RobotMotion) -> np.ndarray:
    """(T, nq) MuJoCo qpos of a trajectory: free joint (position, wxyz quaternion) then the hinges."""
    qpos = np.zeros((motion.num_frames, model.nq))
    qpos[:, 0:3] = motion.root_pos
    qpos[:, 3:7] = motion.root_quat / np.linalg.norm(motion.root_quat, axis=1, keepdims=True)
    qpos[:, _hinge_qpos(model, spec)] = motion.dof_pos
    return qpos


def _hinge_qpos(model: mujoco.MjModel, spec: G1Spec) -> np.ndarray:
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in spec.joint_names])


def hinge_dofs(model: mujoco.MjModel, spec: G1Spec) -> np.ndarray:
    return np.array([model.jnt_dofadr[model.joint(n).id] for n in spec.joint_names])


def finite_difference_qvel_qacc(motion: RobotMotion) -> tuple[np.ndarray, np.ndarray]:
    """(T, 6+29) qvel and qacc in MuJoCo's convention (free joint: world linear, body-frame angular),
    by the central differences of ``robot.post`` applied once for velocity and again for acceleration."""
    fps = motion.fps
    world_ang = angular_velocity(motion.root_quat, fps)
    body_ang = Rotation.from_quat(motion.root_quat, scalar_first=True).inv().apply(world_ang)
    qvel = np.concatenate(
        [linear_velocity(motion.root_pos, fps), body_ang, linear_velocity(motion.dof_pos, fps)], 1
    )
    return qvel, linear_velocity(qvel, fps)


def _geom_parent(model: mujoco.MjModel, body: int) -> int:
    """The nearest ancestor of ``body`` that has geoms (0, the world, if none)."""
    parent = model.body_parentid[body]
    while parent > 0 and model.body_geomnum[parent] == 0:
        parent = model.body_parentid[parent]
    return int(parent)


def collapsed_adjacent_pairs(model: mujoco.MjModel) -> set[tuple[int, int]]:
    """Body pairs adjacent once geom-less bodies are collapsed (sorted id pairs)."""
    pairs = set()
    for b in range(1, model.nbody):
        if model.body_geomnum[b]:
            p = _geom_parent(model, b)
            if p > 0:
                pairs.add((min(b, p), max(b, p)))
    return pairs


def _sole_points(spec: G1Spec, body_pos: np.ndarray, body_mat: np.ndarray) -> list[np.ndarray]:
    """Per foot, (T, K, 3) world sole points (capsule end points, sphere centres, lowered by their radius)
    from the foot bodies' world poses (T, 2, 3), (T, 2, 3, 3)."""
    points = []
    for k, side in enumerate(FOOT_BODIES):
        sole = spec.soles[side]
        p = body_pos[:, k, None, :] + np.einsum("tij,kj->tki", body_mat[:, k], sole.points)
        p[..., 2] -= sole.radius
        points.append(p)
    return points


def contact_track(points: np.ndarray, tol: float = CONTACT_SET_TOL) -> np.ndarray:
    """(T, 2) path of a foot's contact point from its sole points (T, K, 3): each step moves it by the mean
    horizontal displacement of the points within ``tol`` of the lowest one at the step's start (it starts
    at the mean of those points in the first frame).

    These are material points of the sole, so a foot rolling from heel to toe or pivoting on its toe does not
    move its contact (the set of touching points changes, they do not slide), while a sole dragged along the
    floor does; the track's finite difference is the slip velocity that foot skating measures."""
    z = points[..., 2]
    touching = (z <= z.min(axis=1, keepdims=True) + tol)[..., None]  # (T, K, 1)
    step = np.diff(points[..., :2], axis=0)  # (T-1, K, 2)
    slip = (step * touching[:-1]).sum(axis=1) / touching[:-1].sum(axis=1)
    start = (points[0, :, :2] * touching[0]).sum(axis=0) / touching[0].sum()
    return start + np.concatenate([np.zeros((1, 2)), np.cumsum(slip, axis=0)])


def _contacts_pass(spec: G1Spec, model: mujoco.MjModel, qpos: np.ndarray, band: float):
    """Per frame: kinematics and collision, with the robot lowered by ``band`` so that every geom within
    ``band`` of the floor (z = 0) touches it (MuJoCo's broadphase does not honour a plane's margin
    reliably); heights and distances are reported back for the robot where it is."""
    floor = model.geom_bodyid == 0
    skip = collapsed_adjacent_pairs(model)
    data = mujoco.MjData(model)
    feet = [model.body(b).id for b in FOOT_BODIES.values()]
    T = qpos.shape[0]
    floor_dist, floor_geom = np.full(T, np.inf), np.zeros(T, dtype=int)
    body_pos, body_mat = np.zeros((T, 2, 3)), np.zeros((T, 2, 3, 3))
    self_contacts: list[SelfContact] = []
    for t in range(T):
        data.qpos[:] = qpos[t]
        data.qpos[2] -= band
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        body_pos[t] = data.xpos[feet]
        body_mat[t] = data.xmat[feet].reshape(2, 3, 3)
        if data.ncon == 0:
            continue
        geom, dist = data.contact.geom, data.contact.dist
        on_floor = floor[geom[:, 0]] | floor[geom[:, 1]]
        if on_floor.any():
            i = np.argmin(np.where(on_floor, dist, np.inf))
            floor_dist[t] = dist[i] + band
            floor_geom[t] = geom[i, 1] if floor[geom[i, 0]] else geom[i, 0]
        for (g1, g2), d in zip(geom[~on_floor], dist[~on_floor], strict=True):
            b1, b2 = sorted((int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])))
            if d < 0 and (b1, b2) not in skip:
                self_contacts.append(
                    SelfContact(t, *sorted((model.body(b1).name, model.body(b2).name)), -float(d))
                )
    floor_body = [
        model.body(model.geom_bodyid[g]).name if np.isfinite(fd) else ""
        for g, fd in zip(floor_geom, floor_dist, strict=True)
    ]
    body_pos[..., 2] += band
    return floor_dist, floor_body, _sole_points(spec, body_pos, body_mat), self_contacts


def sweep(
    motion: RobotMotion,
    spec: G1Spec,
    collision_model: mujoco.MjModel,
    dynamics_model: mujoco.MjModel,
    *,
    contact_band: float,
    contact_vz: float,
    floor: FloorModel = FloorModel(),
) -> Sweep:
    """Run both MuJoCo passes (``dynamics_model`` gets its constraints switched off, in place). A foot is down
    when its lowest sole point is within ``contact_band`` of the floor, moving slower than ``contact_vz``;
    its sole points within the band then carry floor forces (``physics.dynamics``)."""
    qpos = motion_qpos(collision_model, spec, motion)
    floor_dist, floor_body, soles, self_contacts = _contacts_pass(spec, collision_model, qpos, contact_band)
    sole_h = np.stack([p[..., 2].min(axis=1) for p in soles], axis=1)
    feet_down = metrics.foot_contact(sole_h, motion.fps, contact_band, contact_vz)
    touching = [(p[..., 2] <= contact_band) & feet_down[:, k, None] for k, p in enumerate(soles)]
    qvel, qacc = finite_difference_qvel_qacc(motion)
    dynamics_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    dofs = hinge_dofs(dynamics_model, spec)
    dyn = floor_dynamics(dynamics_model, spec, qpos, qvel, qacc, soles, touching, dofs, floor)
    return Sweep(
        dof_vel=qvel[:, dofs],
        torque=dyn.torque,
        residual_bw=dyn.residual_bw,
        floor_dist=floor_dist,
        floor_body=floor_body,
        support=floor_dist <= contact_band,
        feet_down=feet_down,
        sole_height=sole_h,
        contact_track=np.stack([contact_track(p) for p in soles], axis=1),
        self_contacts=self_contacts,
        com_height=dyn.com_height,
    )
