"""BVH motion files into :class:`HumanMotion`: any rig that a naming scheme or a joint map covers.

The hierarchy is ROOT/JOINT blocks with OFFSET and CHANNELS in any order; an End Site becomes a joint
``<parent>/end`` without channels (the tip of its parent's bone: a wrist or toe for rigs without hand or
toe bones). Rotation channels apply in the order listed, intrinsically, in degrees: ``Zrotation
Yrotation Xrotation`` is ``Rz @ Ry @ Rx``. Position channels, on the root or any other joint, give the
joint's translation from its parent in every frame (a component without a channel keeps its OFFSET).
Writers disagree on what they hold: the translation itself, replacing the OFFSET (as BVH defines it:
CMU, MotionBuilder), or the displacement from the OFFSET (Reallusion CC3 / iClone roots, ReActIdle's
root). A non-root joint takes the reading whose mean over the clip lies nearer its OFFSET (a joint
stays near its rest place): values around the OFFSET replace it, values around zero add to it. The
root's reading is settled once the up axis is known (:func:`ikmr_cli.io.rigs.to_human_motion`: the one
that stands the feet nearer the file's floor). With a zero OFFSET the two agree. Units and axes: see
:mod:`ikmr_cli.io.rigs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.io.amass import MAX_FPS
from ikmr_cli.io.naming import END_SITE, JointMap, as_joint_map
from ikmr_cli.io.read_errors import MotionReadError
from ikmr_cli.io.rigs import to_human_motion
from ikmr_cli.io.source_motion import SourceMotion

_ROTATIONS = {"xrotation": "X", "yrotation": "Y", "zrotation": "Z"}
_POSITIONS = {"xposition": 0, "yposition": 1, "zposition": 2}


@dataclass
class BvhJoint:
    """One joint of the hierarchy: its parent, rest offset and channel names as listed."""

    name: str
    parent: int
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    channels: list[str] = field(default_factory=list)


def _numbers(path: Path, line_no: int, words: list[str], count: int, what: str) -> np.ndarray:
    try:
        values = np.array(words, dtype=np.float64)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,) or not np.isfinite(values).all():
        raise MotionReadError(f"{path}: line {line_no}: {what} needs {count} finite numbers, got {' '.join(words)!r}")
    return values


def parse_hierarchy(path: Path, lines: list[str]) -> tuple[list[BvhJoint], int]:
    """The joints (parents before children, End Sites after every joint) and the index of the MOTION line."""
    joints: list[BvhJoint] = []
    sites: list[BvhJoint] = []
    stack: list[int] = []  # open blocks: joint index, or -1 - i for End Site i
    pending: int | None = None
    for i, raw in enumerate(lines):
        words = raw.split()
        if not words:
            continue
        head = words[0].upper()
        if head == "MOTION":
            if stack or not joints:
                raise MotionReadError(f"{path}: line {i + 1}: MOTION before the hierarchy is complete")
            return joints + sites, i
        if head in ("ROOT", "JOINT"):
            if (head == "ROOT") != (not stack) or len(words) < 2 or (stack and stack[-1] < 0):
                raise MotionReadError(f"{path}: line {i + 1}: unexpected {raw.strip()!r} (one ROOT, then JOINTs)")
            joints.append(BvhJoint(raw.split(None, 1)[1].strip(), stack[-1] if stack else -1))
            pending = len(joints) - 1
        elif head == "END":
            if not stack or stack[-1] < 0:
                raise MotionReadError(f"{path}: line {i + 1}: End Site outside a joint")
            parent = joints[stack[-1]]
            count = sum(s.parent == stack[-1] for s in sites)
            sites.append(BvhJoint(f"{parent.name}{END_SITE}{count + 1 if count else ''}", stack[-1]))
            pending = -len(sites)
        elif head == "{":
            if pending is None:
                raise MotionReadError(f"{path}: line {i + 1}: '{{' without a joint")
            stack.append(pending)
            pending = None
        elif head == "}":
            if not stack:
                raise MotionReadError(f"{path}: line {i + 1}: unbalanced '}}'")
            stack.pop()
        elif head == "OFFSET" and stack:
            node = joints[stack[-1]] if stack[-1] >= 0 else sites[-1 - stack[-1]]
            node.offset = _numbers(path, i + 1, words[1:4], 3, "OFFSET")
        elif head == "CHANNELS" and stack and stack[-1] >= 0:
            n = int(_numbers(path, i + 1, words[1:2], 1, "CHANNELS")[0])
            names = [w.lower() for w in words[2:]]
            if len(names) != n or any(c not in _ROTATIONS and c not in _POSITIONS for c in names):
                raise MotionReadError(f"{path}: line {i + 1}: bad CHANNELS {' '.join(words[1:])!r}")
            joints[stack[-1]].channels = names
        elif head != "HIERARCHY":
            raise MotionReadError(f"{path}: line {i + 1}: unexpected {raw.strip()[:40]!r} in the hierarchy")
    raise MotionReadError(f"{path}: no MOTION section (not a complete BVH file)")


def _frames(path: Path, lines: list[str], start: int, channels: int) -> tuple[np.ndarray, float]:
    """The channel values (T, C) and the frame rate from the MOTION section."""
    header = {}
    for k in (1, 2):
        key, _, value = lines[start + k].partition(":") if start + k < len(lines) else ("", "", "")
        header[key.strip().lower()] = value.strip()
    try:
        frames, dt = int(header["frames"]), float(header["frame time"])
    except (KeyError, ValueError) as err:
        raise MotionReadError(f"{path}: MOTION needs 'Frames: N' and 'Frame Time: seconds' lines") from err
    if not (dt > 0 and 1.0 / dt <= MAX_FPS):
        raise MotionReadError(f"{path}: frame time {dt:g} s is not a frame rate in (0, {MAX_FPS:g}] fps")
    try:
        data = np.array(" ".join(lines[start + 3:]).split(), dtype=np.float64)
    except ValueError as err:
        raise MotionReadError(f"{path}: motion data holds a non-number ({str(err).split(':')[-1].strip()})") from err
    if data.size != frames * channels:
        raise MotionReadError(f"{path}: header says {frames} frames of {channels} channels ({frames * channels} "
                              f"values), the file holds {data.size}")
    if frames < 2:
        raise MotionReadError(f"{path}: {frames} frame(s); a motion needs at least 2")
    if not np.isfinite(data).all():
        raise MotionReadError(f"{path}: motion data holds NaN/Inf values")
    return data.reshape(frames, channels), 1.0 / dt


def _local_rotations(joints: list[BvhJoint], data: np.ndarray) -> np.ndarray:
    """Local rotations (T, J, 3, 3): joints grouped by channel order, one Euler conversion per group."""
    frames = data.shape[0]
    local = np.tile(np.eye(3), (frames, len(joints), 1, 1))
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    col = 0
    for j, joint in enumerate(joints):
        axes = [(col + i, _ROTATIONS[c]) for i, c in enumerate(joint.channels) if c in _ROTATIONS]
        col += len(joint.channels)
        if axes:
            members, cols = groups.setdefault("".join(a for _, a in axes), ([], []))
            members.append(j)
            cols.append([c for c, _ in axes])
    for order, (members, cols) in groups.items():
        angles = data[:, np.asarray(cols)].reshape(-1, len(order))
        mats = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        local[:, members] = mats.reshape(frames, len(members), 3, 3)
    return local


def _translations(joints: list[BvhJoint], data: np.ndarray) -> dict[int, np.ndarray]:
    """Per joint with position channels, its translation from its parent (T, 3): the channel values
    where a component has one, else the OFFSET; for a non-root joint whose channels' mean lies nearer
    zero than the OFFSET, the OFFSET plus them (see the module docstring)."""
    out, col = {}, 0
    for k, joint in enumerate(joints):
        axes = [(col + i, _POSITIONS[c]) for i, c in enumerate(joint.channels) if c in _POSITIONS]
        col += len(joint.channels)
        if not axes:
            continue
        cols, dims = (list(v) for v in zip(*axes, strict=True))
        trans = np.tile(joint.offset, (data.shape[0], 1))
        trans[:, dims] = data[:, cols]
        mean = trans[:, dims].mean(0)
        if k > 0 and np.linalg.norm(mean) < np.linalg.norm(mean - joint.offset[dims]):
            trans[:, dims] += joint.offset[dims]
        out[k] = trans
    return out


def parse_bvh(path: str | Path) -> SourceMotion:
    """Parse a BVH file into its skeleton and global joint rotations (file frame and unit)."""
    path = Path(path)
    try:
        lines = path.read_text(errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise MotionReadError(f"{path}: cannot read as BVH text: {getattr(err, 'strerror', None) or err}") from err
    if not lines or lines[0].strip().upper() != "HIERARCHY":
        raise MotionReadError(f"{path}: not a BVH file (it does not start with HIERARCHY)")
    joints, motion = parse_hierarchy(path, lines)
    data, fps = _frames(path, lines, motion, sum(len(j.channels) for j in joints))
    rot = _local_rotations(joints, data)
    parents = np.array([j.parent for j in joints])
    for k in range(1, len(joints)):  # local to global in place: parents come first
        rot[:, k] = rot[:, parents[k]] @ rot[:, k]
    moved = _translations(joints, data)
    root = moved.pop(0, np.tile(joints[0].offset, (data.shape[0], 1)))
    dims = [_POSITIONS[c] for c in joints[0].channels if c in _POSITIONS]
    root_offset = np.zeros(3)
    root_offset[dims] = joints[0].offset[dims]
    return SourceMotion(names=tuple(j.name for j in joints), parents=parents,
                        offsets=np.stack([j.offset for j in joints]), global_rot=rot, root_pos=root, fps=fps,
                        translations=moved, root_offset=root_offset if root_offset.any() else None)


def read_bvh(path: str | Path, *, joint_map: JointMap | str | Path | None = None,
             body_model: str | Path | None = None) -> HumanMotion:
    """Read a BVH file onto the SMPL topology (rig from the naming schemes, or ``joint_map``)."""
    path = Path(path)
    return to_human_motion(path, parse_bvh(path), fmt="bvh", joint_map=as_joint_map(joint_map),
                           body_model=body_model)
