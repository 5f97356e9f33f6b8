"""Acclaim ASF/AMC (the CMU database's original format) into :class:`HumanMotion`.

The ASF holds the skeleton: units (``length`` L: lengths are inches times L, so a unit is 0.0254 / L m;
``angle`` deg or rad; mass is not used by kinematics), the root's value order and orientation, and per
bone a global rest direction and length, a local frame ``axis`` (angles in the order its letters name)
and the ``dof`` it moves. The AMC holds one block per frame: a frame number, then one line per bone
with its dof values in the ASF's dof order. A bone turns by ``C @ M @ C.T`` from its parent, with C its
axis frame and M its dof rotations applied in the listed order about fixed axes (``rx ry rz`` is
``Rz @ Ry @ Rx``); at rest every rotation is the identity, so the bone tree maps onto the SMPL topology
like a BVH skeleton (:mod:`ikmr_cli.io.rigs`). AMC files carry no frame rate: CMU captures are 120 fps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.io.naming import JointMap, as_joint_map
from ikmr_cli.io.read_errors import MotionReadError
from ikmr_cli.io.rigs import to_human_motion
from ikmr_cli.io.source_motion import SourceMotion

CMU_FPS = 120.0
_ROT_DOFS = ("rx", "ry", "rz")


@dataclass
class AsfBone:
    """One ASF bone (the root is a bone of zero length whose dof are its ``order``)."""

    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.eye(3))  # its local frame C
    dof: tuple[str, ...] = ()


@dataclass
class AsfSkeleton:
    """An ASF file: bones (root first, parents before children), parents, units and rest position."""

    bones: list[AsfBone]
    parents: np.ndarray
    unit_m: float  # metres per length unit
    degrees: bool
    root_position: np.ndarray


def _floats(path: Path, words: list[str], count: int, what: str) -> np.ndarray:
    try:
        values = np.array(words[:count], dtype=np.float64)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,) or not np.isfinite(values).all():
        raise MotionReadError(f"{path}: {what} needs {count} finite numbers, got {' '.join(words)!r}")
    return values


def _frame(path: Path, values: list[str], order: str, degrees: bool, what: str) -> np.ndarray:
    """Rotation matrix of axis angles given in the order its letters name (fixed axes)."""
    if sorted(order.lower()) != ["x", "y", "z"]:
        raise MotionReadError(f"{path}: {what} axis order {order!r} is not a permutation of XYZ")
    return Rotation.from_euler(order.lower(), _floats(path, values, 3, what), degrees=degrees).as_matrix()


def _sections(path: Path, text: str) -> dict[str, list[list[str]]]:
    """Lines (as words) of each ``:keyword`` section, comments dropped."""
    sections: dict[str, list[list[str]]] = {}
    current = None
    for raw in text.splitlines():
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        if words[0].startswith(":"):
            current = words[0][1:].lower()
            sections[current] = [words[1:]] if len(words) > 1 else []
        elif current is not None:
            sections[current].append(words)
    for need in ("root", "bonedata", "hierarchy"):
        if need not in sections:
            raise MotionReadError(f"{path}: not an ASF skeleton (no :{need} section)")
    return sections


def _bones(path: Path, lines: list[list[str]], degrees: bool) -> dict[str, AsfBone]:
    bones: dict[str, AsfBone] = {}
    bone: dict[str, list[str]] | None = None
    for words in lines:
        key = words[0].lower()
        if key == "begin":
            bone = {}
        elif key == "end" and bone is not None:
            if "name" not in bone:
                raise MotionReadError(f"{path}: a bone without a name")
            name = bone["name"][0]
            axis = bone.get("axis", ["0", "0", "0", "XYZ"])
            bones[name] = AsfBone(name=name, direction=_floats(path, bone.get("direction", []), 3, f"bone {name} direction"),
                                  length=float(_floats(path, bone.get("length", []), 1, f"bone {name} length")[0]),
                                  axis=_frame(path, axis[:3], axis[3] if len(axis) > 3 else "XYZ", degrees, f"bone {name}"),
                                  dof=tuple(w.lower() for w in bone.get("dof", [])))
            bone = None
        elif bone is not None and key in ("name", "direction", "length", "axis", "dof"):
            bone[key] = words[1:]
    return bones


def parse_asf(path: str | Path) -> AsfSkeleton:
    """Parse an ASF skeleton file."""
    path = Path(path)
    try:
        sections = _sections(path, path.read_text(errors="strict"))
    except (OSError, UnicodeDecodeError) as err:
        raise MotionReadError(f"{path}: cannot read as ASF text: {getattr(err, 'strerror', None) or err}") from err
    units = {w[0].lower(): w[1].lower() for w in sections.get("units", []) if len(w) > 1}
    degrees = units.get("angle", "deg").startswith("deg")
    try:
        unit_m = 0.0254 / float(units.get("length", "1"))
    except (ValueError, ZeroDivisionError) as err:
        raise MotionReadError(f"{path}: bad :units length {units.get('length')!r}") from err
    root = {w[0].lower(): w[1:] for w in sections["root"] if w}
    order = tuple(w.lower() for w in root.get("order", []))
    if sorted(order) != ["rx", "ry", "rz", "tx", "ty", "tz"]:
        raise MotionReadError(f"{path}: root order {' '.join(order)!r} must list TX TY TZ RX RY RZ")
    frame = _frame(path, root.get("orientation", ["0", "0", "0"]), "".join(root.get("axis", ["XYZ"])), degrees, "root")
    bones = _bones(path, sections["bonedata"], degrees)
    bones["root"] = AsfBone(name="root", axis=frame, dof=order)
    children: dict[str, list[str]] = {}
    for words in sections["hierarchy"]:
        if words[0].lower() not in ("begin", "end"):
            children.setdefault(words[0], []).extend(words[1:])
    order_names, parents = ["root"], [-1]
    for i, name in enumerate(order_names):  # breadth first: parents before children
        for child in children.get(name, []):
            if child not in bones or child in order_names:
                raise MotionReadError(f"{path}: hierarchy names bone '{child}', undefined or listed twice")
            order_names.append(child)
            parents.append(i)
    position = _floats(path, root.get("position", ["0", "0", "0"]), 3, "root position")
    return AsfSkeleton(bones=[bones[n] for n in order_names], parents=np.array(parents), unit_m=unit_m,
                       degrees=degrees, root_position=position)


def parse_amc(path: Path, skeleton: AsfSkeleton) -> tuple[dict[str, np.ndarray], bool]:
    """Per bone named in the AMC, its values (T, dof); and whether angles are in degrees.

    Frame 1 fixes the layout (bone lines and value counts); every frame must repeat it, which lets the
    whole body be split once and read as one (T, tokens) array.
    """
    try:
        lines = path.read_text(errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise MotionReadError(f"{path}: cannot read as AMC text: {getattr(err, 'strerror', None) or err}") from err
    start = next((i for i, ln in enumerate(lines) if ln.strip().isdigit()), len(lines))
    header = [ln.strip().upper() for ln in lines[:start]]
    degrees = ":RADIANS" not in header and (":DEGREES" in header or skeleton.degrees)
    stop = next((i for i in range(start + 1, len(lines)) if lines[i].strip().isdigit()), len(lines))
    first = [ln.split() for ln in lines[start + 1:stop] if ln.strip()]
    known = {b.name: b for b in skeleton.bones}
    for w in first:
        if w[0] not in known:
            raise MotionReadError(f"{path}: bone '{w[0]}' is not in the ASF skeleton")
        if len(w) - 1 != len(known[w[0]].dof):
            raise MotionReadError(f"{path}: bone '{w[0]}' has {len(w) - 1} values, the ASF gives it "
                                  f"{len(known[w[0]].dof)} dof")
    widths = np.cumsum([1] + [len(w) for w in first])
    tokens = np.array("\n".join(lines[start:]).split())
    frames = tokens.size // widths[-1]
    if not first or -(-tokens.size // widths[-1]) < 2:
        raise MotionReadError(f"{path}: not an AMC motion (needs at least 2 numbered frames)")
    layout = tokens[:frames * widths[-1]].reshape(frames, -1)
    names = np.array([w[0] for w in first])
    ok = (layout[:, widths[:-1]] == names).all(axis=1) & np.char.isdigit(layout[:, 0])
    if not ok.all() or tokens.size != frames * widths[-1]:
        bad = int(np.argmin(ok)) if not ok.all() else frames
        raise MotionReadError(f"{path}: frame {bad + 1} does not list the same bones and values as frame 1")
    try:
        values = {str(n): layout[:, s + 1:e].astype(np.float64) for n, s, e in zip(names, widths[:-1], widths[1:],
                                                                                  strict=True)}
    except ValueError as err:
        raise MotionReadError(f"{path}: motion data holds a non-number") from err
    if not all(np.isfinite(v).all() for v in values.values()):
        raise MotionReadError(f"{path}: motion data holds NaN/Inf values")
    return values, degrees


def source_motion(skeleton: AsfSkeleton, values: dict[str, np.ndarray], degrees: bool, fps: float) -> SourceMotion:
    """The ASF tree as a rest-identity skeleton with the AMC's global rotations."""
    frames = next(iter(values.values())).shape[0]
    bones, parents = skeleton.bones, skeleton.parents
    rot = np.tile(np.eye(3), (frames, len(bones), 1, 1))
    for k, bone in enumerate(bones):
        if bone.name not in values:
            continue
        cols = [i for i, d in enumerate(bone.dof) if d in _ROT_DOFS]
        if cols:
            order = "".join(bone.dof[i][1] for i in cols)
            m = Rotation.from_euler(order, values[bone.name][:, cols], degrees=degrees).as_matrix()
            rot[:, k] = bone.axis @ m @ bone.axis.T
    for k in range(1, len(bones)):  # local to global in place: parents come first
        rot[:, k] = rot[:, parents[k]] @ rot[:, k]
    offsets = np.stack([skeleton.root_position] + [bones[p].length * bones[p].direction for p in parents[1:]])
    root = values.get("root")
    root_pos = np.tile(skeleton.root_position, (frames, 1))
    if root is not None:
        for i, d in enumerate(bones[0].dof):
            if d.startswith("t"):
                root_pos[:, "xyz".index(d[1])] = root[:, i]
    return SourceMotion(names=tuple(b.name for b in bones), parents=parents, offsets=offsets, global_rot=rot,
                        root_pos=root_pos, fps=fps)


def find_asf(path: Path) -> Path:
    """The subject's skeleton beside an AMC: ``<subject>.asf`` for ``<subject>_<trial>.amc``, else the
    only .asf in the folder."""
    subject = path.parent / f"{path.stem.split('_')[0]}.asf"
    if subject.is_file():
        return subject
    found = sorted(p for p in path.parent.iterdir() if p.suffix.lower() == ".asf")
    if len(found) == 1:
        return found[0]
    raise MotionReadError(f"{path}: no skeleton {subject.name} beside it ({len(found)} other .asf files); "
                          "pass --asf FILE")


def read_amc(path: str | Path, *, asf: str | Path | None = None, joint_map: JointMap | str | Path | None = None,
             body_model: str | Path | None = None, fps: float = CMU_FPS) -> HumanMotion:
    """Read an AMC motion with its ASF skeleton (beside it, or ``asf``) onto the SMPL topology."""
    path = Path(path)
    if not path.is_file():
        raise MotionReadError(f"{path}: no such file")
    skeleton = parse_asf(Path(asf) if asf is not None else find_asf(path))
    values, degrees = parse_amc(path, skeleton)
    src = source_motion(skeleton, values, degrees, fps)
    return to_human_motion(path, src, fmt="amc", joint_map=as_joint_map(joint_map), unit_scale=skeleton.unit_m,
                           body_model=body_model)
