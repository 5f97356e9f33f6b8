"""Rest alignment: the SMPL joints' global rotations from a rig's, whatever its rest pose and local axes.

Rigs set their joints' local axes and rest poses as they please, so a source joint's rotation is not
the SMPL joint's. SMPL joint j takes the world rotation ``S_k`` of its source joint k, corrected by a
constant ``C_j`` so that j's bone (towards the next mapped joint of its chain) lies along the source
bone: ``G_j = W S_k C_j``, where the per-frame swing W (the identity for a rigid chain) turns the bone
onto the source bone where animated joints between the two ends bend it (not for the bone that ends at
the neck: the collars hang from that joint too, so it keeps its source frame). The corrections are
measured against a reference pose:

- ``rest``, for a file whose rest pose stands like SMPL's (each mapped bone within 120 degrees of
  SMPL's once the pelvises are aligned, so the legs hang below the pelvis: CMU, ASF, T-, A- and
  arms-down rigs): the pelvis correction aligns SMPL's up (pelvis to spine) and left (right hip to
  left hip) with the rest skeleton's, the others are that times the shortest rotation of the bone, and
  a chain end (feet, head, wrists) keeps its parent's correction, so at the source rest pose every
  local rotation is the identity.
- ``motion``, for a rest pose that does not stand (bones along each joint's local axis, as in the CC3
  exports, put the legs along the spine): measured on the clip, in each joint's own frame, so that the
  result does not depend on how the rig's local axes were set. The pelvis's up is its torso direction
  over the clip's most upright quarter and its left the hip line; each bone takes its mean direction,
  turned about itself so that its twist from its parent averages zero; a chain end is turned so that
  its mean local rotation is the identity.

An SMPL joint without a source joint (a rig without collars, toes or a middle spine link) turns with its
parent: identity local rotation, its chain's bend carried by the mapped joints around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.canonical import unit
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.io.naming import JOINT_INDEX
from ikmr_cli.io.source_motion import SourceMotion

_J = JOINT_INDEX
POSED_COS = -0.5  # a rest pose stands like SMPL's when every mapped bone is within 120 degrees of SMPL's
HIPS_ACROSS_COS = 0.5  # the hips are across the torso when the hip line is more than 60 degrees off its up
UPRIGHT_QUANTILE = 0.75  # the motion reference's pelvis up: torso direction over the most upright quarter
OPPOSITE_SIN = 1e-9  # two directions this near to parallel and facing away are opposite
# The child along each joint's chain (-1: a chain end); the pelvis is aligned from hips and spine.
_CHAIN_CHILD = {"left_hip": "left_knee", "right_hip": "right_knee", "spine1": "spine2", "left_knee": "left_ankle",
                "right_knee": "right_ankle", "spine2": "spine3", "left_ankle": "left_foot",
                "right_ankle": "right_foot", "spine3": "neck", "neck": "head", "left_collar": "left_shoulder",
                "right_collar": "right_shoulder", "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
                "left_elbow": "left_wrist", "right_elbow": "right_wrist"}
CHAIN_CHILD = tuple(_J.get(_CHAIN_CHILD.get(n, ""), -1) for n in SMPL_JOINTS)
_LH, _RH = _J["left_hip"], _J["right_hip"]


def _shortest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation (3, 3) taking direction a onto direction b."""
    return Rotation.align_vectors(b[None], a[None])[0].as_matrix()


def shortest_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per frame, the shortest rotation (T, 3, 3) taking unit vector a[t] onto unit vector b[t]."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis, axis=-1), np.sum(a * b, axis=-1)
    flip = (sin < OPPOSITE_SIN) & (cos < 0)  # opposite: half a turn about any axis normal to a
    axis[flip] = np.cross(a[flip], _least_aligned_axes(a[flip]))
    angle = np.arctan2(sin, cos)
    return Rotation.from_rotvec(unit(axis) * angle[:, None]).as_matrix()


def _least_aligned_axes(a: np.ndarray) -> np.ndarray:
    """For each row, the coordinate axis least aligned with it (so that a cross product is non-zero)."""
    return np.eye(3)[np.argmin(np.abs(a), axis=-1)]


def _pelvis_correction(up: np.ndarray, left: np.ndarray, smpl_rest: np.ndarray, up_joint: int) -> np.ndarray:
    """SMPL body frame -> the source pelvis frame: SMPL's up (pelvis to ``up_joint``) onto ``up`` and,
    as near as it allows, SMPL's left (right to left hip) onto ``left``."""
    smpl_pair = np.stack([smpl_rest[up_joint] - smpl_rest[0], smpl_rest[_LH] - smpl_rest[_RH]])
    return Rotation.align_vectors(np.stack([up, left]), smpl_pair, weights=[np.inf, 1.0])[0].as_matrix()


@dataclass(frozen=True)
class Chains:
    """Where each mapped SMPL joint's bone ends: ``child[j]`` the next mapped joint down j's chain whose
    source joint is away from j's (-1: a chain end); ``up`` the joint that gives the pelvis its up."""

    child: tuple[int, ...]
    up: int


def chains(idx: np.ndarray, pos: np.ndarray, eps: float) -> Chains:
    """The bone ends (see :class:`Chains`) from the source joints' mean distances over the clip."""
    def apart(a: int, b: int) -> bool:
        return bool(np.linalg.norm(pos[:, idx[a]] - pos[:, idx[b]], axis=-1).mean() > eps)
    child = []
    for j in range(NUM_JOINTS):
        c = CHAIN_CHILD[j] if idx[j] >= 0 else -1
        while c >= 0 and not (idx[c] >= 0 and apart(j, c)):
            c = CHAIN_CHILD[c]
        child.append(c)
    up = next((j for j in (_J["spine3"], _J["neck"], _J["head"]) if idx[j] >= 0 and apart(0, j)), _J["head"])
    return Chains(tuple(child), up)


def rest_corrections(idx: np.ndarray, chain: Chains, src_rest: np.ndarray, smpl_rest: np.ndarray) -> np.ndarray:
    """Per-SMPL-joint corrections C (22, 3, 3) against the file's rest pose: SMPL body frame -> the source
    joint's rest frame."""
    c0 = _pelvis_correction(src_rest[idx[chain.up]] - src_rest[idx[0]], src_rest[idx[_LH]] - src_rest[idx[_RH]],
                            smpl_rest, chain.up)
    corr = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    corr[0] = c0
    for j in range(1, NUM_JOINTS):
        corr[j] = corr[SMPL_PARENTS[j]]  # chain ends (and unmapped joints) keep the parent's correction
        c = chain.child[j]
        bone = src_rest[idx[c]] - src_rest[idx[j]] if c >= 0 else np.zeros(3)
        if np.linalg.norm(bone) > 0:
            corr[j] = c0 @ _shortest(smpl_rest[c] - smpl_rest[j], c0.T @ bone)
    return corr


def rest_stands(idx: np.ndarray, chain: Chains, src_rest: np.ndarray, smpl_rest: np.ndarray, eps: float) -> bool:
    """Whether the file's rest pose stands like SMPL's: hips across the torso, and every mapped bone
    within 120 degrees of SMPL's once the pelvises are aligned (a rig whose bones all run along one
    local axis has its legs along its spine at rest, so it fails)."""
    up, left = src_rest[idx[chain.up]] - src_rest[idx[0]], src_rest[idx[_LH]] - src_rest[idx[_RH]]
    if min(np.linalg.norm(up), np.linalg.norm(left)) <= eps or abs(unit(up) @ unit(left)) > HIPS_ACROSS_COS:
        return False
    c0 = _pelvis_correction(up, left, smpl_rest, chain.up)
    for j, c in enumerate(chain.child):
        if c < 0:
            continue
        bone = c0.T @ (src_rest[idx[c]] - src_rest[idx[j]])
        if np.linalg.norm(bone) <= eps or unit(bone) @ unit(smpl_rest[c] - smpl_rest[j]) < POSED_COS:
            return False
    return True


def _twist(rot: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Twist angles (T,) of rotations (T, 3, 3) about a unit axis (swing-twist, the twist applied first)."""
    q = Rotation.from_matrix(rot).as_quat(canonical=True)  # x, y, z, w with w >= 0
    return 2.0 * np.arctan2(q[:, :3] @ axis, q[:, 3])


def _local_frames(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors v (T, 3) in the frames of rotations rot (T, 3, 3): rot^T v."""
    return np.einsum("tji,tj->ti", rot, v)


def _motion_pelvis(s0: np.ndarray, pos: np.ndarray, idx: np.ndarray, chain: Chains, smpl_rest: np.ndarray,
                   up_file: np.ndarray) -> np.ndarray:
    """The pelvis correction against the clip: its torso direction over the most upright quarter of the
    clip and its hip line, in the pelvis's own frame."""
    torso = unit(pos[:, idx[chain.up]] - pos[:, idx[0]])
    upright = torso @ up_file >= np.quantile(torso @ up_file, UPRIGHT_QUANTILE)
    up = _local_frames(s0[upright], torso[upright]).mean(0)
    left = _local_frames(s0, unit(pos[:, idx[_LH]] - pos[:, idx[_RH]])).mean(0)
    return _pelvis_correction(up, left, smpl_rest, chain.up)


def global_rotations(src: SourceMotion, idx: np.ndarray, pos: np.ndarray, chain: Chains, smpl_rest: np.ndarray,
                     corr: np.ndarray | None, up_file: np.ndarray) -> np.ndarray:
    """SMPL global rotations (T, 22, 3, 3) in the file's frame (module docstring): corrections ``corr``
    from the rest pose, or (None) measured on the clip."""
    s = src.global_rot
    glob = np.empty(s.shape[:1] + (NUM_JOINTS, 3, 3))
    for j in range(NUM_JOINTS):
        k, p, c = idx[j], SMPL_PARENTS[j], chain.child[j]
        if k < 0:  # unmapped: turns with its parent
            glob[:, j] = glob[:, p]
        elif j == 0:
            glob[:, 0] = s[:, k] @ (corr[0] if corr is not None else _motion_pelvis(s[:, k], pos, idx, chain,
                                                                                    smpl_rest, up_file))
        elif c < 0:  # a chain end: the parent's correction, or a mean local rotation of identity
            to_parent = np.swapaxes(glob[:, p], -1, -2) @ s[:, k]
            glob[:, j] = s[:, k] @ (corr[j] if corr is not None else Rotation.from_matrix(to_parent).mean().inv()
                                    .as_matrix())
        else:
            bone = unit(smpl_rest[c] - smpl_rest[j])
            target = unit(pos[:, idx[c]] - pos[:, k])
            g = s[:, k] @ (corr[j] if corr is not None else _shortest(bone, _local_frames(s[:, k], target).mean(0)))
            if c != _J["neck"]:  # the torso's top keeps its source frame: the collars hang from it too
                g = shortest_rotations(g @ bone, target) @ g
            if corr is None:  # turned about the bone so that its twist from the parent averages zero
                twist = _twist(np.swapaxes(glob[:, p], -1, -2) @ g, bone)
                mean = np.arctan2(np.sin(twist).mean(), np.cos(twist).mean())
                g = g @ Rotation.from_rotvec(-mean * bone).as_matrix()
            glob[:, j] = g
    return glob
