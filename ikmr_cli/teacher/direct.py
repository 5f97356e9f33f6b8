"""The paper's "rudimentary kinematic joint mapping": human joint rotations read off as G1 hinge angles.

Each G1 hinge group (hip 3, knee 1, ankle 2, waist 3, shoulder 3, elbow 1, wrist 3) sits between two
links whose human counterparts are two SMPL joints. The human's rotation between those joints,
carried into the G1 link frames by the rest-pose relation (``ik.IKSolver.rest_offsets``), is split
into Euler angles in the group's joint-axis order (scipy, intrinsic). The fixed rotations between the
G1's hinge links are calibrated at the joint zero (minus the Euler angles of the zero-pose relative
rotation): exact for the hip and knee tilts, which turn about the pitch axis; the shoulder's 16 deg
tilted pitch axis is read as if it were straight (the rudimentary part). The rest pose itself is no
calibration point: the T-pose shoulder (roll 90 deg) is the Euler split's gimbal lock. Angles are clamped to the limits; the root is the
scaled human pelvis with the pelvis orientation. No optimisation: cheap, and a reference point.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.errors import InputError
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import clamp_to_limits, ground_align
from ikmr_cli.teacher.ik import IKConfig, body_rotations, ik_kinematics, ik_solver
from ikmr_cli.teacher.scaling import compute_scaling

_AXIS = {(1.0, 0.0, 0.0): "X", (0.0, 1.0, 0.0): "Y", (0.0, 0.0, 1.0): "Z"}


@dataclass(frozen=True)
class Limb:
    """A G1 hinge group between ``parent_body`` and ``child_body``, driven by the human's rotation
    from ``parent_joint`` to ``child_joint``; ``joints`` in chain order (the Euler order)."""

    parent_joint: str
    child_joint: str
    parent_body: str
    child_body: str
    joints: tuple[str, ...]


def _limbs() -> tuple[Limb, ...]:
    limbs = [Limb("pelvis", "spine3", "pelvis", "torso_link", ("waist_yaw", "waist_roll", "waist_pitch"))]
    for s in ("left", "right"):
        limbs += [
            Limb("pelvis", f"{s}_hip", "pelvis", f"{s}_hip_yaw_link", (f"{s}_hip_pitch", f"{s}_hip_roll", f"{s}_hip_yaw")),
            Limb(f"{s}_hip", f"{s}_knee", f"{s}_hip_yaw_link", f"{s}_knee_link", (f"{s}_knee",)),
            Limb(f"{s}_knee", f"{s}_ankle", f"{s}_knee_link", f"{s}_ankle_roll_link",
                 (f"{s}_ankle_pitch", f"{s}_ankle_roll")),
            Limb("spine3", f"{s}_shoulder", "torso_link", f"{s}_shoulder_yaw_link",
                 (f"{s}_shoulder_pitch", f"{s}_shoulder_roll", f"{s}_shoulder_yaw")),
            Limb(f"{s}_shoulder", f"{s}_elbow", f"{s}_shoulder_yaw_link", f"{s}_elbow_link", (f"{s}_elbow",)),
            Limb(f"{s}_elbow", f"{s}_wrist", f"{s}_elbow_link", f"{s}_wrist_yaw_link",
                 (f"{s}_wrist_roll", f"{s}_wrist_pitch", f"{s}_wrist_yaw")),
        ]
    return tuple(limbs)


LIMBS: tuple[Limb, ...] = _limbs()


def _euler(rel: np.ndarray, axes: str) -> np.ndarray:
    """Intrinsic Euler angles (..., len(axes)) of rotations (..., 3, 3); one- and two-axis groups take
    the leading angles of a full three-axis split (the remaining axis is what the G1 cannot follow)."""
    full = axes + "".join(a for a in "XYZ" if a not in axes)
    flat = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_euler(full)
    return flat[:, : len(axes)].reshape(*rel.shape[:-2], len(axes))


@lru_cache(maxsize=1)
def _axes(joint_names: tuple[str, ...]) -> dict[str, str]:
    model = ik_solver(IKConfig()).model
    return {n: _AXIS[tuple(np.round(model.joint(n).axis, 6) + 0.0)] for n in joint_names}


def retarget_direct(motion: HumanMotion) -> RobotMotion:
    """G1 trajectory at the motion's fps by per-limb Euler decomposition (no IK)."""
    if motion.num_frames < 1:
        raise ValueError(f"{motion.source}: the clip has no frames")
    if motion.positions is not None:
        raise InputError(f"{motion.source}: --method direct reads joint rotations off as hinge angles, and joint "
                         "positions carry none (their twists are unmeasured); use --method ikmr or ik")
    solver = ik_solver(IKConfig())
    model, spec = solver.model, solver.spec
    rest_q = solver.rest_pose(motion.offsets)
    zero_q = np.zeros_like(rest_q)
    zero_q[3] = 1.0
    _, grot = human_fk(np.asarray(motion.quats, dtype=np.float64), np.asarray(motion.root_pos), motion.offsets)
    r0 = SMPL_REST_TO_WORLD.as_matrix()
    names = [f"{j}_joint" for limb in LIMBS for j in limb.joints]
    axes = _axes(tuple(names))
    dof = np.zeros((motion.num_frames, len(spec.joint_names)))
    for limb in LIMBS:
        gp, gc = body_rotations(model, rest_q, (limb.parent_body, limb.child_body))
        hp, hc = grot[:, SMPL_JOINTS.index(limb.parent_joint)], grot[:, SMPL_JOINTS.index(limb.child_joint)]
        # G1 link targets R_h C_b with C_b = R0^T G_b: relative rotation parent -> child link.
        rel = (gp.T @ r0) @ np.swapaxes(hp, -1, -2) @ hc @ (r0.T @ gc)
        order = "".join(axes[f"{j}_joint"] for j in limb.joints)
        idx = [spec.joint_names.index(f"{j}_joint") for j in limb.joints]
        zp, zc = body_rotations(model, zero_q, (limb.parent_body, limb.child_body))
        calib = -_euler(zp.T @ zc, order)
        dof[:, idx] = _euler(rel, order) + calib
    root_rot = grot[:, 0] @ (r0.T @ body_rotations(model, rest_q, ("pelvis",))[0])
    scaling = compute_scaling(motion.offsets, model)
    robot = RobotMotion(
        fps=motion.fps,
        root_pos=np.asarray(motion.root_pos) * scaling.leg_ratio,
        root_quat=Rotation.from_matrix(root_rot).as_quat(scalar_first=True),
        dof_pos=dof,
        source=motion.source,
    )
    return ground_align(clamp_to_limits(robot, spec), ik_kinematics())
