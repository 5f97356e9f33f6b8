"""Skeleton rigs (BVH, ASF/AMC) onto the SMPL 22-joint topology: naming schemes, joint maps, units,
axes and the rest-pose alignment shared by the BVH and ASF/AMC readers.

A parsed file is a :class:`SourceMotion`: the file's own skeleton (its rest pose is every rotation at
identity), global joint rotations per frame and the root path, in the file's frame and units. A rig
(a built-in naming scheme or a user's joint map) names the source joint of each SMPL joint.

Rest-pose alignment: SMPL joint j takes the global rotation ``S_k`` of its source joint k, corrected at
rest by ``C_j`` so that j's rest bone (towards the next mapped joint of its chain) lies along the source
rest bone: ``G_j = S_k C_j``. The pelvis correction aligns SMPL's up (pelvis to spine) and left (right
hip to left hip) with the source rest skeleton's; the other corrections are that times the shortest
rotation of the bone in the body frame; a chain end (feet, head, wrists) keeps its parent's correction,
so at the source rest pose its local rotation is the identity. An SMPL joint without a source joint (a
rig without collars, toes or a middle spine link) turns with its parent: identity local rotation, its
chain's bend carried by the mapped joints around it. Offsets are the SMPL mean skeleton (or the user's
body model), and the root path is scaled by the leg-length ratio SMPL / source so that steps match.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS, HumanMotion
from ikmr_cli.human.skeleton import BodyModelError, leg_length, rest_joints, rest_offsets
from ikmr_cli.io.readers import MotionReadError

CMU_UNIT_M = 0.0254 / 0.45  # CMU/Acclaim length unit: inches times 0.45 (0.056444 m)
UNITS_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": CMU_UNIT_M}
SMPL_HEAD_TO_ANKLE_M = 1.50  # bone-path length head -> neck -> spine -> pelvis -> hip -> knee -> ankle
AXES = {"x": 0, "y": 1, "z": 2}
_J = {name: i for i, name in enumerate(SMPL_JOINTS)}
# Joints every rig must map: the limbs, the head and the pelvis.
CORE = tuple(_J[n] for n in ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
                              "right_ankle", "head", "left_shoulder", "right_shoulder", "left_elbow",
                              "right_elbow", "left_wrist", "right_wrist"))
# The child along each joint's chain (-1: a chain end); the pelvis is aligned from hips and spine.
_CHAIN_CHILD = {"left_hip": "left_knee", "right_hip": "right_knee", "spine1": "spine2", "left_knee": "left_ankle",
                "right_knee": "right_ankle", "spine2": "spine3", "left_ankle": "left_foot",
                "right_ankle": "right_foot", "spine3": "neck", "neck": "head", "left_collar": "left_shoulder",
                "right_collar": "right_shoulder", "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
                "left_elbow": "left_wrist", "right_elbow": "right_wrist"}
CHAIN_CHILD = tuple(_J.get(_CHAIN_CHILD.get(n, ""), -1) for n in SMPL_JOINTS)


class UnknownRigError(MotionReadError):
    """A skeleton whose joint names match no built-in scheme; the message carries a joint-map template."""


@dataclass
class SourceMotion:
    """A skeleton animation as parsed, in the file's own frame and length unit.

    The rest pose is every joint rotation at identity; ``offsets[k]`` is joint k's rest position
    relative to its parent (parents come before children), ``global_rot`` the joints' rotations in
    the file's world frame and ``root_pos`` joint 0's position per frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for joint 0
    offsets: np.ndarray  # (J, 3)
    global_rot: np.ndarray  # (T, J, 3, 3)
    root_pos: np.ndarray  # (T, 3)
    fps: float


@dataclass
class JointMap:
    """A user's rig description: source joint -> SMPL joint, and optional axes and unit."""

    joints: dict[str, str] | None = None  # None: use the built-in naming schemes
    up_axis: str | None = None  # e.g. "y", "z", "-z"; None: detected (head above the feet)
    forward_axis: str | None = None  # the rest pose's facing; None: from the hips (left x up)
    unit_scale: float | None = None  # metres per file unit; None: the file's unit or detected


@dataclass(frozen=True)
class Rig:
    """A resolved rig: the source joint index of each SMPL joint (-1: none) and where it came from."""

    name: str
    index: tuple[int, ...]


def _scheme(pelvis: str, hip: str, knee: str, ankle: str, toe: str, spine: tuple[str, str, str], neck: str,
            head: str, collar: str, shoulder: str, elbow: str, wrist: str, sides: tuple[str, str]) -> dict:
    """SMPL joint -> candidate source names (``{s}`` is the side prefix, candidates split by '|')."""
    limbs = {"hip": hip, "knee": knee, "ankle": ankle, "foot": toe, "collar": collar, "shoulder": shoulder,
             "elbow": elbow, "wrist": wrist}
    out = {"pelvis": pelvis, "spine1": spine[0], "spine2": spine[1], "spine3": spine[2], "neck": neck,
           "head": head}
    for side, prefix in zip(("left", "right"), sides, strict=True):
        out.update({f"{side}_{k}": v.replace("{s}", prefix) for k, v in limbs.items()})
    return {k: tuple(v.split("|")) for k, v in out.items()}


# Built-in naming schemes, matched without namespace and case. CMU rigs have two neck links: SMPL's neck
# takes the upper one (cgspeed Neck1 / Neck, ASF upperneck), whose bone ends at the head.
SCHEMES: dict[str, dict[str, tuple[str, ...]]] = {
    "cmu-cgspeed": _scheme("Hips", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase", ("LowerBack", "Spine", "Spine1"),
                           "Neck1", "Head", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", ("Left", "Right")),
    "cmu-cgspeed-hip-knee": _scheme("Hips", "{s}Hip", "{s}Knee", "{s}Ankle", "{s}Toe", ("lowerback", "Chest", "Chest2"),
                                    "Neck", "Head", "{s}Collar", "{s}Shoulder", "{s}Elbow", "{s}Wrist",
                                    ("Left", "Right")),
    "lafan1": _scheme("Hips", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}Toe", ("Spine", "Spine1", "Spine2"), "Neck",
                      "Head", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", ("Left", "Right")),
    "mixamo": _scheme("Hips", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase", ("Spine", "Spine1", "Spine2"), "Neck",
                      "Head", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", ("Left", "Right")),
    "daz-secondlife": _scheme("hip", "{s}Thigh|{s}ThighBend", "{s}Shin", "{s}Foot", "{s}Toe",
                              ("abdomen|abdomenLower", "abdomen2|abdomenUpper", "chest|chestUpper"),
                              "neck|neckLower", "head", "{s}Collar", "{s}Shldr|{s}ShldrBend",
                              "{s}ForeArm|{s}ForearmBend", "{s}Hand", ("l", "r")),
    "cmu-asf": _scheme("root", "{s}femur", "{s}tibia", "{s}foot", "{s}toes", ("lowerback", "upperback", "thorax"),
                       "upperneck", "head", "{s}clavicle", "{s}humerus", "{s}radius", "{s}wrist", ("l", "r")),
}


def _key(name: str) -> str:
    """Name as matched against the schemes: no namespace (``mixamorig:Hips`` -> ``hips``), any case."""
    return name.rsplit(":", 1)[-1].strip().lower()


def joint_map_template(names: tuple[str, ...] | list[str]) -> str:
    """A JSON joint map to fill in: every joint name found, each mapped to "" (fill in an SMPL joint)."""
    template = {"up_axis": None, "forward_axis": None, "unit_scale": None, "joints": dict.fromkeys(names, "")}
    return json.dumps(template)


def _match_scheme(names: tuple[str, ...], scheme: dict[str, tuple[str, ...]]) -> list[int]:
    keys: dict[str, int] = {}
    for i, n in enumerate(names):
        keys.setdefault(_key(n), i)
    return [next((keys[c.lower()] for c in scheme.get(j, ()) if c.lower() in keys), -1) for j in SMPL_JOINTS]


def _unknown(path: Path, names: tuple[str, ...], why: str) -> UnknownRigError:
    return UnknownRigError(
        f"{path}: {why}; joints found: {', '.join(names)}; pass --joint-map FILE (JSON or YAML, source joint "
        f"-> one of: {', '.join(SMPL_JOINTS)}); template: {joint_map_template(names)}")


def resolve_rig(path: Path, names: tuple[str, ...], joint_map: JointMap | None = None) -> Rig:
    """The rig of a skeleton: the user's joint map when it names joints, else the best built-in scheme."""
    if joint_map is not None and joint_map.joints:
        where = {n: i for i, n in enumerate(names)} | {_key(n): i for i, n in enumerate(names) if _key(n)}
        index = [-1] * NUM_JOINTS
        for src, dst in joint_map.joints.items():
            if src not in where and _key(src) not in where:
                raise MotionReadError(f"{path}: joint map names '{src}', which the skeleton lacks")
            index[_J[dst]] = where.get(src, where.get(_key(src)))
        missing = [SMPL_JOINTS[j] for j in CORE if index[j] < 0]
        if missing:
            raise _unknown(path, names, f"the joint map leaves {', '.join(missing)} unmapped")
        return Rig("joint-map", tuple(index))
    best: Rig | None = None
    for name, scheme in SCHEMES.items():
        index = _match_scheme(names, scheme)
        if all(index[j] >= 0 for j in CORE) and (best is None or _count(index) > _count(best.index)):
            best = Rig(name, tuple(index))
    if best is None:
        raise _unknown(path, names, "unknown rig (joint names match no built-in scheme)")
    return best


def _count(index: tuple[int, ...] | list[int]) -> int:
    return sum(i >= 0 for i in index)


def _axis(path: Path, text: object, what: str) -> np.ndarray:
    """A signed unit axis from "x", "-y", "+z"."""
    s = str(text).strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in AXES:
        raise MotionReadError(f"{path}: {what} must be one of x, y, z, -x, -y, -z; got {text!r}")
    v = np.zeros(3)
    v[AXES[s]] = sign
    return v


def load_joint_map(path: str | Path) -> JointMap:
    """Read a joint map (JSON or YAML): ``joints`` {source: SMPL}, optional ``up_axis``, ``forward_axis``,
    ``unit_scale``; entries mapped to "" or null are ignored (so a filled-in template loads as it is)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise MotionReadError(f"{path}: cannot read joint map: {err.strerror or err}") from err
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise MotionReadError(f"{path}: joint map is not valid {path.suffix.lstrip('.').upper() or 'YAML'}: "
                              f"{str(err).splitlines()[0]}") from err
    if not isinstance(data, dict):
        raise MotionReadError(f"{path}: joint map must be a mapping with 'joints' and optional axes/unit")
    unknown = set(data) - {"joints", "up_axis", "forward_axis", "unit_scale"}
    if unknown:
        raise MotionReadError(f"{path}: joint map has unknown keys {sorted(unknown)}")
    raw = data.get("joints") or {}
    if not isinstance(raw, dict):
        raise MotionReadError(f"{path}: joint map 'joints' must map source joint names to SMPL joint names")
    joints = {str(k): str(v) for k, v in raw.items() if v not in (None, "")}
    bad = sorted(v for v in joints.values() if v not in _J)
    if bad:
        raise MotionReadError(f"{path}: joint map targets {bad} are not SMPL joints ({', '.join(SMPL_JOINTS)})")
    twice = sorted({v for v in joints.values() if list(joints.values()).count(v) > 1})
    if twice:
        raise MotionReadError(f"{path}: joint map maps several source joints to {twice}")
    for key in ("up_axis", "forward_axis"):
        if data.get(key) is not None:
            _axis(path, data[key], key)
    scale = data.get("unit_scale")
    if scale is not None and (not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0):
        raise MotionReadError(f"{path}: joint map unit_scale must be a positive number (metres per file unit)")
    return JointMap(joints=joints or None, up_axis=data.get("up_axis"), forward_axis=data.get("forward_axis"),
                    unit_scale=None if scale is None else float(scale))


def as_joint_map(joint_map: JointMap | str | Path | None) -> JointMap | None:
    """A JointMap from a file path (loaded) or as given."""
    return load_joint_map(joint_map) if isinstance(joint_map, str | Path) else joint_map


def rest_positions(offsets: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Joint rest positions (J, 3): offsets accumulated down the tree."""
    pos = offsets.astype(np.float64).copy()
    for k, p in enumerate(parents):
        if p >= 0:
            pos[k] += pos[p]
    return pos


def source_positions(src: SourceMotion) -> np.ndarray:
    """World joint positions (T, J, 3) of the source skeleton in its own frame and unit."""
    pos = np.empty(src.global_rot.shape[:2] + (3,))
    for k, p in enumerate(src.parents):
        pos[:, k] = src.root_pos if p < 0 else pos[:, p] + src.global_rot[:, p] @ src.offsets[k]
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


def world_rotation(path: Path, rig: Rig, src: SourceMotion, pos: np.ndarray, jm: JointMap | None) -> np.ndarray:
    """Rotation (3, 3) from the file's frame to the z-up world: up -> +z, the rest pose's forward -> -y
    (as AMASS holds CMU captures), left = up x forward -> +x."""
    idx = rig.index
    if jm is not None and jm.up_axis is not None:
        up = _axis(path, jm.up_axis, "up_axis")
    else:  # the head is above the ankles on average over the clip
        feet = 0.5 * (pos[:, idx[_J["left_ankle"]]] + pos[:, idx[_J["right_ankle"]]])
        d = pos[:, idx[_J["head"]]] - feet
        up = _snap((d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)).mean(0))
    if jm is not None and jm.forward_axis is not None:
        fwd = _axis(path, jm.forward_axis, "forward_axis")
        if abs(fwd @ up) > 0.5:
            raise MotionReadError(f"{path}: forward_axis {jm.forward_axis!r} is not orthogonal to the up axis")
    else:  # left x up at rest, else in the first frame
        rest = rest_positions(src.offsets, src.parents)
        fwd = np.zeros(3)
        for left in (rest[idx[_J["left_hip"]]] - rest[idx[_J["right_hip"]]],
                     pos[0, idx[_J["left_hip"]]] - pos[0, idx[_J["right_hip"]]]):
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


def rest_corrections(rig: Rig, src_rest: np.ndarray, smpl_rest: np.ndarray, eps: float) -> np.ndarray:
    """Per-SMPL-joint rest corrections C (22, 3, 3): SMPL body frame -> the source joint's rest frame."""
    idx = rig.index
    up = next((j for j in (_J["spine3"], _J["neck"], _J["head"])
               if idx[j] >= 0 and np.linalg.norm(src_rest[idx[j]] - src_rest[idx[0]]) > eps), _J["head"])
    src_pair = np.stack([src_rest[idx[up]] - src_rest[idx[0]],
                         src_rest[idx[_J["left_hip"]]] - src_rest[idx[_J["right_hip"]]]])
    smpl_pair = np.stack([smpl_rest[up] - smpl_rest[0], smpl_rest[_J["left_hip"]] - smpl_rest[_J["right_hip"]]])
    c0 = Rotation.align_vectors(src_pair, smpl_pair, weights=[np.inf, 1.0])[0].as_matrix()
    corr = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    corr[0] = c0
    for j in range(1, NUM_JOINTS):
        corr[j] = corr[SMPL_PARENTS[j]]  # chain ends (and unmapped joints) keep the parent's correction
        if idx[j] < 0:
            continue
        c = CHAIN_CHILD[j]
        while c >= 0:  # the next mapped joint down the chain whose rest bone has a length
            bone = src_rest[idx[c]] - src_rest[idx[j]] if idx[c] >= 0 else np.zeros(3)
            if np.linalg.norm(bone) > eps:
                corr[j] = c0 @ _shortest(smpl_rest[c] - smpl_rest[j], c0.T @ bone)
                break
            c = CHAIN_CHILD[c]
    return corr


def to_human_motion(path: Path, src: SourceMotion, *, fmt: str, joint_map: JointMap | None = None,
                    unit_scale: float | None = None, body_model: str | Path | None = None) -> HumanMotion:
    """Map a parsed rig onto the SMPL topology (see the module docstring) as a :class:`HumanMotion`.

    ``unit_scale`` is the file's own statement of its unit (ASF); the joint map's overrides it, and
    without either the unit is detected from the skeleton's height.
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
    world = world_rotation(path, rig, src, pos, joint_map)
    src_rest = rest_positions(src.offsets, src.parents) * unit_scale
    legs = [np.linalg.norm(src_rest[idx[_J[f"{s}_knee"]]] - src_rest[idx[_J[f"{s}_hip"]]])
            + np.linalg.norm(src_rest[idx[_J[f"{s}_ankle"]]] - src_rest[idx[_J[f"{s}_knee"]]]) for s in ("left", "right")]
    if min(legs) <= 0:
        raise MotionReadError(f"{path}: the legs of the skeleton have no length")
    corr = rest_corrections(rig, src_rest, rest_joints(offsets), eps=1e-3 * float(np.mean(legs)))
    mapped = np.flatnonzero(idx >= 0)
    glob = np.empty(src.global_rot.shape[:1] + (NUM_JOINTS, 3, 3))
    glob[:, mapped] = src.global_rot[:, idx[mapped]] @ corr[mapped]
    for j in np.flatnonzero(idx < 0):  # unmapped: turns with its parent
        glob[:, j] = glob[:, SMPL_PARENTS[j]]
    local = np.empty_like(glob)
    local[:, 0] = world @ glob[:, 0]
    parents = np.asarray(SMPL_PARENTS[1:])
    local[:, 1:] = np.swapaxes(glob[:, parents], -1, -2) @ glob[:, 1:]
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(-1, NUM_JOINTS, 4)
    scale = leg_length(offsets) / float(np.mean(legs))
    root = pos[:, idx[0]] @ world.T * (unit_scale * scale)
    present = tuple(SMPL_JOINTS[j] for j in mapped)
    return HumanMotion(fps=src.fps, root_pos=root, quats=quats, offsets=offsets, source=str(path),
                       format=f"{fmt}:{rig.name}", joints_present=present)
