"""Which source joint is which SMPL joint: the built-in naming schemes, the user's joint maps and the
rig they resolve to (used by the BVH and ASF/AMC readers through :mod:`ikmr_cli.io.rigs`).

Names match without namespace and case (``mixamorig:Hips`` is ``hips``). A BVH End Site is a joint
named ``<parent>/end`` (it has no channels), so that a rig without hand or toe bones can give its
forearm's or foot's tip as the wrist or toe; end sites are left out of templates and error lists.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS
from ikmr_cli.io.read_errors import MotionReadError

END_SITE = "/end"  # suffix of an End Site's name: "<parent>/end"
AXES = {"x": 0, "y": 1, "z": 2}
REFERENCE_POSES = ("rest", "motion")  # what the rest alignment measures bones against (see rigs.py)
JOINT_INDEX = {name: i for i, name in enumerate(SMPL_JOINTS)}
# Joints every rig must map: the limbs, the head and the pelvis.
CORE = tuple(JOINT_INDEX[n] for n in ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
                             "right_ankle", "head", "left_shoulder", "right_shoulder", "left_elbow",
                             "right_elbow", "left_wrist", "right_wrist"))


class UnknownRigError(MotionReadError):
    """A skeleton whose joint names match no built-in scheme; the message carries a joint-map template."""


@dataclass
class JointMap:
    """A user's rig description: source joint -> SMPL joint, and optional axes, unit and reference. Its
    positions form, for a joint-position file (``io.positions``), maps the file's ``joint_names`` entries
    or column indices ("0", "1", ...) to SMPL joints; ``up_axis`` and ``unit_scale`` apply there too."""

    joints: dict[str, str] | None = None  # None: use the built-in naming schemes
    up_axis: str | None = None  # e.g. "y", "z", "-z"; None: detected (head above the feet)
    forward_axis: str | None = None  # the rest pose's facing; None: from the hips (left x up)
    unit_scale: float | None = None  # metres per file unit; None: the file's unit or detected
    reference_pose: str | None = None  # "rest" or "motion" (REFERENCE_POSES); None: detected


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


# Built-in naming schemes. CMU rigs have two neck links: SMPL's neck takes the upper one (cgspeed Neck1 /
# Neck, ASF upperneck), whose bone ends at the head. Reallusion CC3 / iClone / Character Creator: the
# pelvis is CC_Base_Hip (parent of the legs' CC_Base_Pelvis and of the spine), the neck the lower of its
# two twist links; its twist, share and finger bones are not mapped (composed into the mapped ones).
# Blender (.L/.R): a rig without hand or toe bones gives the tip (End Site) of its forearm or foot.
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
    "reallusion-cc3": _scheme("CC_Base_Hip", "CC_Base_{s}_Thigh", "CC_Base_{s}_Calf", "CC_Base_{s}_Foot",
                              "CC_Base_{s}_ToeBase", ("CC_Base_Waist", "CC_Base_Spine01", "CC_Base_Spine02"),
                              "CC_Base_NeckTwist01", "CC_Base_Head", "CC_Base_{s}_Clavicle", "CC_Base_{s}_Upperarm",
                              "CC_Base_{s}_Forearm", "CC_Base_{s}_Hand", ("L", "R")),
    "blender": _scheme("pelvis", "thigh{s}", "shin{s}", "foot{s}", f"toe{{s}}|foot{{s}}{END_SITE}",
                       ("spine", "spine.001", "spine.002|chest"), "neck", "head|face", "shoulder{s}",
                       "upper_arm{s}", "forearm{s}", f"hand{{s}}|forearm{{s}}{END_SITE}", (".L", ".R")),
}


def key(name: str) -> str:
    """Name as matched against the schemes: no namespace (``mixamorig:Hips`` -> ``hips``), any case."""
    return name.rsplit(":", 1)[-1].strip().lower()


def is_end_site(name: str) -> bool:
    """Whether a source joint is a BVH End Site (no channels, the tip of its parent's bone)."""
    return name.endswith(END_SITE)


def joint_map_template(names: tuple[str, ...] | list[str]) -> str:
    """A JSON joint map to fill in: every joint name found, each mapped to "" (fill in an SMPL joint)."""
    template = {"up_axis": None, "forward_axis": None, "unit_scale": None, "reference_pose": None,
                "joints": dict.fromkeys((n for n in names if not is_end_site(n)), "")}
    return json.dumps(template)


def _match_scheme(names: tuple[str, ...], scheme: dict[str, tuple[str, ...]]) -> list[int]:
    keys: dict[str, int] = {}
    for i, n in enumerate(names):
        keys.setdefault(key(n), i)
    return [next((keys[c.lower()] for c in scheme.get(j, ()) if c.lower() in keys), -1) for j in SMPL_JOINTS]


def _unknown(path: Path, names: tuple[str, ...], why: str) -> UnknownRigError:
    found = [n for n in names if not is_end_site(n)]
    return UnknownRigError(
        f"{path}: {why}; joints found: {', '.join(found)}; pass --joint-map FILE (JSON or YAML, source joint "
        f"-> one of: {', '.join(SMPL_JOINTS)}); template: {joint_map_template(found)}")


def _count(index: tuple[int, ...] | list[int]) -> int:
    return sum(i >= 0 for i in index)


def resolve_rig(path: Path, names: tuple[str, ...], joint_map: JointMap | None = None) -> Rig:
    """The rig of a skeleton: the user's joint map when it names joints, else the best built-in scheme."""
    if joint_map is not None and joint_map.joints:
        where = {n: i for i, n in enumerate(names)} | {key(n): i for i, n in enumerate(names) if key(n)}
        index = [-1] * NUM_JOINTS
        for src, dst in joint_map.joints.items():
            if src not in where and key(src) not in where:
                raise MotionReadError(f"{path}: joint map names '{src}', which the skeleton lacks")
            index[JOINT_INDEX[dst]] = where.get(src, where.get(key(src)))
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


def parse_axis(path: Path, text: object, what: str) -> np.ndarray:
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
    ``unit_scale``, ``reference_pose``; entries mapped to "" or null are ignored (so a filled-in template
    loads as it is)."""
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
    unknown = set(data) - {"joints", "up_axis", "forward_axis", "unit_scale", "reference_pose"}
    if unknown:
        raise MotionReadError(f"{path}: joint map has unknown keys {sorted(unknown)}")
    raw = data.get("joints") or {}
    if not isinstance(raw, dict):
        raise MotionReadError(f"{path}: joint map 'joints' must map source joint names to SMPL joint names")
    joints = {str(k): str(v) for k, v in raw.items() if v not in (None, "")}
    bad = sorted(v for v in joints.values() if v not in JOINT_INDEX)
    if bad:
        raise MotionReadError(f"{path}: joint map targets {bad} are not SMPL joints ({', '.join(SMPL_JOINTS)})")
    twice = sorted({v for v in joints.values() if list(joints.values()).count(v) > 1})
    if twice:
        raise MotionReadError(f"{path}: joint map maps several source joints to {twice}")
    for name in ("up_axis", "forward_axis"):
        if data.get(name) is not None:
            parse_axis(path, data[name], name)
    scale = data.get("unit_scale")
    if scale is not None and (not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0):
        raise MotionReadError(f"{path}: joint map unit_scale must be a positive number (metres per file unit)")
    reference = data.get("reference_pose")
    if reference is not None and reference not in REFERENCE_POSES:
        raise MotionReadError(f"{path}: joint map reference_pose must be one of {', '.join(REFERENCE_POSES)}; "
                              f"got {reference!r}")
    return JointMap(joints=joints or None, up_axis=data.get("up_axis"), forward_axis=data.get("forward_axis"),
                    unit_scale=None if scale is None else float(scale), reference_pose=reference)


def as_joint_map(joint_map: JointMap | str | Path | None) -> JointMap | None:
    """A JointMap from a file path (loaded) or as given."""
    return load_joint_map(joint_map) if isinstance(joint_map, str | Path) else joint_map
