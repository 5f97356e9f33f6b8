"""Skeleton rigs (BVH, ASF/AMC) onto the SMPL 22-joint topology: units, axes and the rest alignment
shared by the BVH and ASF/AMC readers (which source joint is which SMPL joint: :mod:`ikmr_cli.io.naming`).

A parsed file is a :class:`SourceMotion`: the file's own skeleton (its rest pose is every rotation at
identity), global joint rotations per frame, the root path and the per-frame translations of any other
joint that has them, in the file's frame and units. Forward kinematics of the whole source tree gives
every joint's world position and rotation, so that unmapped joints (twist, share and finger bones, a
second pelvis or neck link, a static reference root) are composed into the mapped joints below them.

Rest alignment: SMPL joint j takes the world rotation ``S_k`` of its source joint k, corrected by a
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
parent: identity local rotation, its chain's bend carried by the mapped joints around it. Offsets are the
SMPL mean skeleton (or the user's body model), and the root path is scaled by the leg-length ratio SMPL /
source so that steps match.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS, HumanMotion
from ikmr_cli.human.skeleton import BodyModelError, leg_length, rest_joints, rest_offsets
from ikmr_cli.io.naming import JOINT_INDEX, JointMap, Rig, parse_axis, resolve_rig
from ikmr_cli.io.readers import MotionReadError

_J = JOINT_INDEX
CMU_UNIT_M = 0.0254 / 0.45  # CMU/Acclaim length unit: inches times 0.45 (0.056444 m)
UNITS_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": CMU_UNIT_M}
SMPL_HEAD_TO_ANKLE_M = 1.50  # bone-path length head -> neck -> spine -> pelvis -> hip -> knee -> ankle
POSED_COS = -0.5  # a rest pose stands like SMPL's when every mapped bone is within 120 degrees of SMPL's
UPRIGHT_QUANTILE = 0.75  # the motion reference's pelvis up: torso direction over the most upright quarter
# The child along each joint's chain (-1: a chain end); the pelvis is aligned from hips and spine.
_CHAIN_CHILD = {"left_hip": "left_knee", "right_hip": "right_knee", "spine1": "spine2", "left_knee": "left_ankle",
                "right_knee": "right_ankle", "spine2": "spine3", "left_ankle": "left_foot",
                "right_ankle": "right_foot", "spine3": "neck", "neck": "head", "left_collar": "left_shoulder",
                "right_collar": "right_shoulder", "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
                "left_elbow": "left_wrist", "right_elbow": "right_wrist"}
CHAIN_CHILD = tuple(_J.get(_CHAIN_CHILD.get(n, ""), -1) for n in SMPL_JOINTS)
_LH, _RH = _J["left_hip"], _J["right_hip"]


@dataclass
class SourceMotion:
    """A skeleton animation as parsed, in the file's own frame and length unit.

    The rest pose is every joint rotation at identity; ``offsets[k]`` is joint k's rest position
    relative to its parent (parents come before children), ``global_rot`` the joints' rotations in
    the file's world frame, ``root_pos`` joint 0's position per frame and ``translations[k]`` (T, 3)
    the local translation of a non-root joint with position channels, which replaces its offset.
    ``root_offset`` is the root's OFFSET along its position channels where those may hold the
    displacement from it (BVH writers differ): :func:`to_human_motion` adds it to the whole skeleton
    when that stands the feet nearer the file's floor (height 0 along the up axis).
    """

    names: tuple[str, ...]
    parents: np.ndarray  # (_J,) int, -1 for joint 0
    offsets: np.ndarray  # (_J, 3)
    global_rot: np.ndarray  # (T, _J, 3, 3)
    root_pos: np.ndarray  # (T, 3)
    fps: float
    translations: dict[int, np.ndarray] = field(default_factory=dict)
    root_offset: np.ndarray | None = None


def rest_positions(offsets: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Joint rest positions (_J, 3): offsets accumulated down the tree."""
    pos = offsets.astype(np.float64).copy()
    for k, p in enumerate(parents):
        if p >= 0:
            pos[k] += pos[p]
    return pos


def source_positions(src: SourceMotion) -> np.ndarray:
    """World joint positions (T, _J, 3) of the source skeleton in its own frame and unit: every joint's
    translation (offset, or its channels) turned by all its ancestors' rotations."""
    pos = np.empty(src.global_rot.shape[:2] + (3,))
    for k, p in enumerate(src.parents):
        if p < 0:
            pos[:, k] = src.root_pos
        elif k in src.translations:
            pos[:, k] = pos[:, p] + np.einsum("tij,tj->ti", src.global_rot[:, p], src.translations[k])
        else:
            pos[:, k] = pos[:, p] + src.global_rot[:, p] @ src.offsets[k]
    return pos


def _path_length(parents: np.ndarray, offsets: np.ndarray, a: int, b: int) -> float:
    """Sum of bone lengths on the tree path between joints a and b."""
    def up(k: int) -> list[int]:
        chain = [k]
        while parents[chain[-1]] >= 0:
            chain.append(int(parents[chain[-1]]))
        return chain
    ua, ub = up(a), up(b)
    common = set(ua) & set(ub)
    bones = [k for k in ua + ub if k not in common]
    return float(np.linalg.norm(offsets[bones], axis=1).sum())


def detect_unit(path: Path, height: float) -> float:
    """Metres per file unit from the head-to-ankle bone path: the unit of UNITS_M that makes it closest
    to the SMPL mean skeleton's (a person of 0.6 to 2.2 times that passes)."""
    if not np.isfinite(height) or height <= 0:
        raise MotionReadError(f"{path}: degenerate skeleton (head-to-ankle length {height:g})")
    name = min(UNITS_M, key=lambda u: abs(np.log(height * UNITS_M[u] / SMPL_HEAD_TO_ANKLE_M)))
    ratio = height * UNITS_M[name] / SMPL_HEAD_TO_ANKLE_M
    if not 0.6 <= ratio <= 2.2:
        raise MotionReadError(f"{path}: cannot tell the length unit from a head-to-ankle length of {height:g} "
                              "file units; set unit_scale (metres per unit) in a --joint-map file")
    return UNITS_M[name]


def _snap(v: np.ndarray) -> np.ndarray:
    """The signed coordinate axis nearest to v."""
    out = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    out[k] = np.sign(v[k]) or 1.0
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def world_rotation(path: Path, rig: Rig, src: SourceMotion, pos: np.ndarray, jm: JointMap | None,
                   use_rest: bool = True) -> np.ndarray:
    """Rotation (3, 3) from the file's frame to the z-up world: up -> +z, the rest pose's forward (the
    first frame's where the rest pose does not stand, ``use_rest`` False) -> -y (as AMASS holds CMU
    captures), left = up x forward -> +x."""
    idx = rig.index
    if jm is not None and jm.up_axis is not None:
        up = parse_axis(path, jm.up_axis, "up_axis")
    else:  # the head is above the ankles on average over the clip
        feet = 0.5 * (pos[:, idx[_J["left_ankle"]]] + pos[:, idx[_J["right_ankle"]]])
        up = _snap(_unit(pos[:, idx[_J["head"]]] - feet).mean(0))
    if jm is not None and jm.forward_axis is not None:
        fwd = parse_axis(path, jm.forward_axis, "forward_axis")
        if abs(fwd @ up) > 0.5:
            raise MotionReadError(f"{path}: forward_axis {jm.forward_axis!r} is not orthogonal to the up axis")
    else:  # left x up at rest, else in the first frame
        rest = rest_positions(src.offsets, src.parents)
        fwd = np.zeros(3)
        lefts = [rest[idx[_LH]] - rest[idx[_RH]]] if use_rest else []
        for left in lefts + [pos[0, idx[_LH]] - pos[0, idx[_RH]]]:
            f = np.cross(left, up)
            if np.linalg.norm(f) > 0.5 * np.linalg.norm(left) > 0:
                fwd = _snap(f)
                break
        if not fwd.any():
            fwd = _snap(np.cross(up, _snap(np.roll(up, 1))))  # no usable hips: any axis orthogonal to up
    src_basis = np.stack([np.cross(up, fwd), up, fwd], axis=1)  # columns: left, up, forward
    world_basis = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # columns: +x, +z, -y
    return world_basis @ src_basis.T


def _shortest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation (3, 3) taking direction a onto direction b."""
    return Rotation.align_vectors(b[None], a[None])[0].as_matrix()


def _swings(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per frame, the shortest rotation (T, 3, 3) taking unit vector a[t] onto unit vector b[t]."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis, axis=-1), np.sum(a * b, axis=-1)
    flip = (sin < 1e-9) & (cos < 0)  # opposite: half a turn about any axis normal to a
    axis[flip] = np.cross(a[flip], _snap_rows(a[flip]))
    angle = np.arctan2(sin, cos)
    return Rotation.from_rotvec(_unit(axis) * angle[:, None]).as_matrix()


def _snap_rows(a: np.ndarray) -> np.ndarray:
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
    if min(np.linalg.norm(up), np.linalg.norm(left)) <= eps or abs(_unit(up) @ _unit(left)) > 0.5:
        return False
    c0 = _pelvis_correction(up, left, smpl_rest, chain.up)
    for j, c in enumerate(chain.child):
        if c < 0:
            continue
        bone = c0.T @ (src_rest[idx[c]] - src_rest[idx[j]])
        if np.linalg.norm(bone) <= eps or _unit(bone) @ _unit(smpl_rest[c] - smpl_rest[j]) < POSED_COS:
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
    torso = _unit(pos[:, idx[chain.up]] - pos[:, idx[0]])
    upright = torso @ up_file >= np.quantile(torso @ up_file, UPRIGHT_QUANTILE)
    up = _local_frames(s0[upright], torso[upright]).mean(0)
    left = _local_frames(s0, _unit(pos[:, idx[_LH]] - pos[:, idx[_RH]])).mean(0)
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
            bone = _unit(smpl_rest[c] - smpl_rest[j])
            target = _unit(pos[:, idx[c]] - pos[:, k])
            g = s[:, k] @ (corr[j] if corr is not None else _shortest(bone, _local_frames(s[:, k], target).mean(0)))
            if c != _J["neck"]:  # the torso's top keeps its source frame: the collars hang from it too
                g = _swings(g @ bone, target) @ g
            if corr is None:  # turned about the bone so that its twist from the parent averages zero
                twist = _twist(np.swapaxes(glob[:, p], -1, -2) @ g, bone)
                mean = np.arctan2(np.sin(twist).mean(), np.cos(twist).mean())
                g = g @ Rotation.from_rotvec(-mean * bone).as_matrix()
            glob[:, j] = g
    return glob


def _root_reading(pos: np.ndarray, idx: np.ndarray, offset: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The root OFFSET where the root's channels are displacements from it (the reading that stands the
    feet nearer height 0: their lowest twentieth of frames), else zero."""
    feet = [idx[_J[n]] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot") if idx[_J[n]] >= 0]
    ground = float(np.quantile((pos[:, feet] @ up).min(axis=1), 0.05))
    return offset if abs(ground + offset @ up) < abs(ground) else np.zeros(3)


def to_human_motion(path: Path, src: SourceMotion, *, fmt: str, joint_map: JointMap | None = None,
                    unit_scale: float | None = None, body_model: str | Path | None = None) -> HumanMotion:
    """Map a parsed rig onto the SMPL topology (see the module docstring) as a :class:`HumanMotion`.

    ``unit_scale`` is the file's own statement of its unit (ASF); the joint map's overrides it, and
    without either the unit is detected from the skeleton's height. The reference pose is the joint
    map's ``reference_pose``, else the rest pose where it stands like SMPL's, else the motion.
    """
    rig = resolve_rig(path, src.names, joint_map)
    idx = np.asarray(rig.index)
    try:
        offsets = rest_offsets("neutral", None, body_model)
    except BodyModelError:
        raise
    except ValueError as err:
        raise MotionReadError(f"{path}: {err}") from err
    if joint_map is not None and joint_map.unit_scale is not None:
        unit_scale = joint_map.unit_scale
    if unit_scale is None:
        unit_scale = detect_unit(path, _path_length(src.parents, src.offsets, idx[_J["head"]], idx[_J["left_ankle"]]))
    pos = source_positions(src)
    pos_m = pos * unit_scale
    legs = [np.linalg.norm(pos_m[:, idx[_J[f"{s}_knee"]]] - pos_m[:, idx[_J[f"{s}_hip"]]], axis=-1).mean()
            + np.linalg.norm(pos_m[:, idx[_J[f"{s}_ankle"]]] - pos_m[:, idx[_J[f"{s}_knee"]]], axis=-1).mean()
            for s in ("left", "right")]
    if min(legs) <= 0:
        raise MotionReadError(f"{path}: the legs of the skeleton have no length")
    eps = 1e-3 * float(np.mean(legs))
    chain = chains(idx, pos_m, eps)
    smpl_rest = rest_joints(offsets)
    src_rest = rest_positions(src.offsets, src.parents) * unit_scale
    reference = joint_map.reference_pose if joint_map is not None else None
    if reference is None:
        reference = "rest" if rest_stands(idx, chain, src_rest, smpl_rest, eps) else "motion"
    world = world_rotation(path, rig, src, pos, joint_map, use_rest=reference == "rest")
    up = world.T @ np.array([0.0, 0.0, 1.0])  # the file's up axis
    if src.root_offset is not None:
        pos_m += _root_reading(pos_m, idx, src.root_offset * unit_scale, up)
    corr = rest_corrections(idx, chain, src_rest, smpl_rest) if reference == "rest" else None
    glob = global_rotations(src, idx, pos_m, chain, smpl_rest, corr, up)
    local = np.empty_like(glob)
    local[:, 0] = world @ glob[:, 0]
    parents = np.asarray(SMPL_PARENTS[1:])
    local[:, 1:] = np.swapaxes(glob[:, parents], -1, -2) @ glob[:, 1:]
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(-1, NUM_JOINTS, 4)
    scale = leg_length(offsets) / float(np.mean(legs))
    root = pos_m[:, idx[0]] @ world.T * scale
    present = tuple(SMPL_JOINTS[j] for j in np.flatnonzero(idx >= 0))
    return HumanMotion(fps=src.fps, root_pos=root, quats=quats, offsets=offsets, source=str(path),
                       format=f"{fmt}:{rig.name}", joints_present=present)
