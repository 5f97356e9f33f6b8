"""The Unitree G1 (29 DoF) as the project sees it: joint order, limits, key bodies, foot soles, sites.

Everything is read from a compiled MJCF (the project's ``assets/g1/g1.xml`` by default, or another G1
MJCF with the same joint names, e.g. an official one with meshes), except the motor velocity limits,
which MJCF cannot express: those come from the fact sheet (Unitree motor specs) and live in
``VELOCITY_LIMITS`` below.

Key bodies are the link frames whose origins sit at the centres of the matching human joints, so that
key-body positions can be compared with (scaled) SMPL joint positions:

- hip: ``*_hip_roll_link``, the origin of the roll axis, between the pitch axis (3 cm above) and the yaw
  axis (which runs down the thigh): the nearest frame to the centre of the three hip axes.
- knee: ``*_knee_link`` (on the knee axis). ankle: ``*_ankle_roll_link`` (1.8 cm below the pitch axis,
  on the roll axis).
- shoulder: ``*_shoulder_roll_link``, where the pitch and roll axes meet and the yaw axis (along the
  upper arm) passes within 6 mm: the ball-joint centre.
- elbow: ``*_elbow_link`` (on the elbow axis). wrist: ``*_wrist_yaw_link``, the last wrist axis, the
  pivot of the hand; the palm centre is the ``*_palm`` site 8 cm beyond it.
- pelvis: ``pelvis`` (the floating base). torso: ``torso_link``, whose origin is the waist joint
  (4.4 cm above the pelvis origin), the counterpart of the SMPL spine joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli import paths
from ikmr_cli.errors import InputError

# Unitree motor velocity limits (rad/s), from the public G1 fact sheet (g1_29dof.json); the order is `dof_order`.
VELOCITY_LIMITS: dict[str, float] = {
    "left_hip_pitch_joint": 32.0,
    "left_hip_roll_joint": 20.0,
    "left_hip_yaw_joint": 32.0,
    "left_knee_joint": 20.0,
    "left_ankle_pitch_joint": 37.0,
    "left_ankle_roll_joint": 37.0,
    "right_hip_pitch_joint": 32.0,
    "right_hip_roll_joint": 20.0,
    "right_hip_yaw_joint": 32.0,
    "right_knee_joint": 20.0,
    "right_ankle_pitch_joint": 37.0,
    "right_ankle_roll_joint": 37.0,
    "waist_yaw_joint": 32.0,
    "waist_roll_joint": 37.0,
    "waist_pitch_joint": 37.0,
    "left_shoulder_pitch_joint": 37.0,
    "left_shoulder_roll_joint": 37.0,
    "left_shoulder_yaw_joint": 37.0,
    "left_elbow_joint": 37.0,
    "left_wrist_roll_joint": 37.0,
    "left_wrist_pitch_joint": 22.0,
    "left_wrist_yaw_joint": 22.0,
    "right_shoulder_pitch_joint": 37.0,
    "right_shoulder_roll_joint": 37.0,
    "right_shoulder_yaw_joint": 37.0,
    "right_elbow_joint": 37.0,
    "right_wrist_roll_joint": 37.0,
    "right_wrist_pitch_joint": 22.0,
    "right_wrist_yaw_joint": 22.0,
}

# The project's joint order (the fact sheet's `dof_order`): left leg 6, right leg 6, waist 3, arms 7 + 7.
DOF_ORDER: tuple[str, ...] = tuple(VELOCITY_LIMITS)
NUM_DOF = len(DOF_ORDER)

# Semantic name -> G1 body whose frame origin sits at that human joint centre (see module docstring).
KEY_BODIES: dict[str, str] = {
    "pelvis": "pelvis",
    "torso": "torso_link",
    "left_hip": "left_hip_roll_link",
    "right_hip": "right_hip_roll_link",
    "left_knee": "left_knee_link",
    "right_knee": "right_knee_link",
    "left_ankle": "left_ankle_roll_link",
    "right_ankle": "right_ankle_roll_link",
    "left_shoulder": "left_shoulder_roll_link",
    "right_shoulder": "right_shoulder_roll_link",
    "left_elbow": "left_elbow_link",
    "right_elbow": "right_elbow_link",
    "left_wrist": "left_wrist_yaw_link",
    "right_wrist": "right_wrist_yaw_link",
}

FOOT_BODIES: dict[str, str] = {"left": "left_ankle_roll_link", "right": "right_ankle_roll_link"}
PALM_SITES: dict[str, str] = {"left": "left_palm", "right": "right_palm"}

# Collision capsules that can meet in a motion (the teacher's collision limit, the refinement's penalty):
# each arm's forearm, wrist and hand against the trunk and thighs, and one leg against the other.
ARM_GEOMS: dict[str, tuple[str, ...]] = {
    side: (f"{side}_elbow_yaw_collision", f"{side}_wrist_collision", f"{side}_hand_collision")
    for side in ("left", "right")
}
BODY_GEOMS: tuple[str, ...] = (
    "torso_collision", "pelvis_collision", "left_hip_collision", "right_hip_collision",
    "left_thigh_collision", "right_thigh_collision",
)  # fmt: skip
LEG_GEOMS: dict[str, tuple[str, ...]] = {
    side: (f"{side}_thigh_collision", f"{side}_shin_collision", f"{side}_linkage_brace_collision")
    for side in ("left", "right")
}


@dataclass(frozen=True)
class BodyPoint:
    """A point fixed in a body's frame (a site)."""

    body: str
    pos: np.ndarray  # (3,) in the body frame


@dataclass(frozen=True)
class SolePoints:
    """A foot's collision shapes as points plus radii: the lowest point of a capsule is its lowest end
    point minus its radius (a sphere: its centre minus its radius), so these describe the sole exactly."""

    body: str
    points: np.ndarray  # (K, 3) capsule end points / sphere centres in the body frame
    radius: np.ndarray  # (K,)


@dataclass(frozen=True)
class G1Spec:
    """Joint order and limits, bodies, key bodies, foot soles and sites of one G1 MJCF."""

    xml: Path
    joint_names: tuple[str, ...]  # DOF_ORDER
    lower: np.ndarray  # (29,) rad
    upper: np.ndarray  # (29,) rad
    vel_limit: np.ndarray  # (29,) rad/s
    effort_limit: np.ndarray  # (29,) N m
    body_names: tuple[str, ...]  # every body of the MJCF except the world, in MJCF order
    key_bodies: dict[str, str]
    soles: dict[str, SolePoints]  # "left"/"right"
    sites: dict[str, BodyPoint]  # every site of the MJCF by name (feet, palms, IMUs)

    @property
    def palms(self) -> dict[str, BodyPoint]:
        """The palm centres ("left"/"right"); the project's MJCF has them, other G1 MJCFs may not."""
        missing = [name for name in PALM_SITES.values() if name not in self.sites]
        if missing:
            raise InputError(f"{self.xml}: G1 MJCF has no site {', '.join(missing)}")
        return {side: self.sites[name] for side, name in PALM_SITES.items()}


@lru_cache(maxsize=8)
def mass_properties(xml: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each body's mass (B,) and centre of mass in its own frame (B, 3), MJCF order without the world body."""
    model = load_mj_model(xml, scene=False)
    return np.array(model.body_mass[1:]), np.array(model.body_ipos[1:])


def load_mj_model(xml: str | Path | None = None, scene: bool = True) -> mujoco.MjModel:
    """Compile the G1 MJCF; ``scene`` adds the floor (the project's scene.xml, or a plane for ``xml``)."""
    if xml is None:
        path = paths.G1_SCENE_XML if scene else paths.G1_XML
        return mujoco.MjModel.from_xml_path(str(path))
    path = Path(xml)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        if scene and not any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms):
            spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05])
        return spec.compile()
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot load MJCF: {str(exc).splitlines()[0]}") from exc


def load_spec(xml: str | Path | None = None) -> G1Spec:
    """Read the G1 facts from an MJCF (default: the project's own)."""
    return spec_from_model(load_mj_model(xml, scene=False), Path(xml) if xml is not None else paths.G1_XML)


def spec_from_model(model: mujoco.MjModel, xml: Path) -> G1Spec:
    """Read the G1 facts from a compiled model; ``xml`` only names it in messages."""
    joint_ids = [_joint_id(model, name, xml) for name in DOF_ORDER]
    ranges = model.jnt_range[joint_ids]
    body_names = tuple(model.body(b).name for b in range(1, model.nbody))
    for name in (*KEY_BODIES.values(), *FOOT_BODIES.values()):
        if name not in body_names:
            raise InputError(f"{xml}: G1 MJCF has no body {name!r}")
    sites = {
        model.site(s).name: BodyPoint(model.body(model.site_bodyid[s]).name, model.site_pos[s].copy())
        for s in range(model.nsite)
    }
    return G1Spec(
        xml=xml,
        joint_names=DOF_ORDER,
        lower=ranges[:, 0].copy(),
        upper=ranges[:, 1].copy(),
        vel_limit=np.array([VELOCITY_LIMITS[n] for n in DOF_ORDER]),
        effort_limit=np.array([_effort_limit(model, j, xml) for j in joint_ids]),
        body_names=body_names,
        key_bodies=dict(KEY_BODIES),
        soles={side: _sole_points(model, body, xml) for side, body in FOOT_BODIES.items()},
        sites=sites,
    )


def _joint_id(model: mujoco.MjModel, name: str, xml: Path) -> int:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if jid < 0:
        raise InputError(f"{xml}: G1 MJCF has no joint {name!r}")
    if model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE or not model.jnt_limited[jid]:
        raise InputError(f"{xml}: joint {name!r} is not a limited hinge")
    return jid


def _effort_limit(model: mujoco.MjModel, jid: int, xml: Path) -> float:
    """Motor torque limit: the joint's actuatorfrcrange, else its actuator's forcerange, else the
    control range of a plain motor (torque = gear * ctrl, as in Unitree's own MJCF)."""
    if model.jnt_actfrclimited[jid]:
        return float(np.abs(model.jnt_actfrcrange[jid]).max())
    for a in np.flatnonzero((model.actuator_trnid[:, 0] == jid) & (model.actuator_trntype == 0)):
        if model.actuator_forcelimited[a]:
            return float(np.abs(model.actuator_forcerange[a]).max())
        is_motor = model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        if is_motor and model.actuator_ctrllimited[a]:
            return float(np.abs(model.actuator_ctrlrange[a]).max() * abs(model.actuator_gear[a, 0]))
    raise InputError(f"{xml}: no torque limit for joint {model.joint(jid).name!r}")


def _sole_points(model: mujoco.MjModel, body: str, xml: Path) -> SolePoints:
    """The colliding capsules and spheres of a foot body (the G1 MJCFs use one or the other) as
    capsule end points / sphere centres plus radii, in the body frame."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    points, radius = [], []
    for g in np.flatnonzero(model.geom_bodyid == bid):
        if not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = Rotation.from_quat(model.geom_quat[g], scalar_first=True).apply(
                [0.0, 0.0, model.geom_size[g, 1]]
            )
            points += [model.geom_pos[g] + half, model.geom_pos[g] - half]
            radius += [model.geom_size[g, 0]] * 2
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            points.append(model.geom_pos[g])
            radius.append(model.geom_size[g, 0])
    if not points:
        raise InputError(f"{xml}: foot body {body!r} has no collision capsules or spheres")
    return SolePoints(body, np.array(points), np.array(radius))
