"""Joint-position files: a ``.npy`` array (frames, joints, 3), or an ``.npz`` with ``joints`` and optional
``fps``, ``up_axis``, ``joint_names`` and ``unit_scale`` (metres per unit), read into a :class:`HumanMotion`.

The keypoint set (``io.position_layouts``) comes from ``--layout``, else a joint map's positions form
(its ``joints`` map ``joint_names`` entries, or column indices, to SMPL joints), else the joint count:
22 and 24 are SMPL, 17 Human3.6M. What the file does not say is taken from HumanML3D (20 fps, y up,
facing +z, floor at y = 0), said once on stderr; ``--input-fps`` and ``--up-axis`` override the file.
Jittery keypoints (video lifters) are filtered over time, clean ones left as they are; the joints a set
lacks, the clip's one skeleton and its rotations are derived (``io.position_fit``).

Nothing is unpickled: MDM's ``results.npy`` (a pickled dict) gets a line saying how to save its
``motion`` array as a plain ``.npy``. A wrong shape, non-finite frames, a zero-length bone, an
implausible size or an unknown joint count is one line naming the file and the reason.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ikmr_cli.files import first_line, open_npz
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, HumanMotion, PositionSource
from ikmr_cli.human.resample import source_times
from ikmr_cli.io.naming import CORE, JOINT_INDEX, JointMap, key
from ikmr_cli.io.position_fit import (
    PARENTS,
    complete_joints,
    edge_lengths,
    frame_median,
    global_rotations,
    jitter,
    local_quaternions,
    skeleton,
    smooth_jitter,
    steady_lengths,
)
from ikmr_cli.io.position_layouts import BY_COUNT, HANDS, HUMANML3D_FPS, HUMANML3D_UP, LAYOUTS, file_axes
from ikmr_cli.io.read_errors import MotionReadError

LEG_RANGE_M = (0.25, 2.0)  # hip-to-ankle length along the bones of a plausible body, m
ZERO_BONE_M = 1e-3
MDM_HINT = ("save its motion array as a plain .npy: r = np.load(path, allow_pickle=True).item(); "
            "np.save('motion.npy', r['motion'][0].transpose(2, 0, 1))  # (frames, 22, 3), only for a file you trust")
_said: set[str] = set()


@dataclass(frozen=True)
class PositionOptions:
    """Run-wide settings of joint-position files: ``fps`` (``--input-fps``), ``up_axis`` (``--up-axis``),
    ``layout`` (``--layout``: one of ``LAYOUTS``); None: from the file, else the default. ``denoise``
    False leaves jittery keypoints unfiltered (``position_fit.smooth_jitter``; for measuring the filter)."""

    fps: float | None = None
    up_axis: str | None = None
    layout: str | None = None
    denoise: bool = True


def _notice_once(topic: str, text: str) -> None:
    """Print a notice the first time this process meets ``topic``."""
    if topic not in _said:
        _said.add(topic)
        print(f"notice: {text}", file=sys.stderr)


def is_positions_npz(path: Path) -> bool:
    """Whether an .npz holds joint positions (a ``joints`` entry and no AMASS ``poses``)."""
    with open_npz(path, MotionReadError) as npz:
        return "joints" in npz.files and "poses" not in npz.files


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise MotionReadError(f"{path}: a pickled object (MDM's results.npy is a pickled dict), which ikmr "
                                  f"never unpickles; {MDM_HINT}") from None
        raise MotionReadError(f"{path}: not a .npy array ({first_line(exc)})") from None
    except (OSError, EOFError) as exc:
        raise MotionReadError(f"{path}: unreadable .npy ({first_line(exc)})") from None


def _scalar(path: Path, value: np.ndarray, name: str, kind: type) -> object:
    if value.ndim != 0:
        raise MotionReadError(f"{path}: '{name}' must be a single value, got shape {value.shape}")
    try:
        out = kind(value.item())
    except (TypeError, ValueError):
        raise MotionReadError(f"{path}: '{name}' is not a {kind.__name__}: {value.item()!r}") from None
    if kind is float and not (np.isfinite(out) and out > 0):
        raise MotionReadError(f"{path}: '{name}' must be a positive number, got {out}")
    return out


def _read_file(path: Path) -> tuple[np.ndarray, dict[str, object]]:
    """The joints array and the file's own statements (fps, up_axis, joint_names, unit_scale)."""
    if path.suffix.lower() == ".npy":
        return _load_npy(path), {}
    with open_npz(path, MotionReadError) as npz:
        joints = npz["joints"]
        meta: dict[str, object] = {}
        for name, kind in (("fps", float), ("up_axis", str), ("unit_scale", float)):
            if name in npz.files:
                meta[name] = _scalar(path, npz[name], name, kind)
        if "joint_names" in npz.files:
            names = npz["joint_names"]
            if names.ndim != 1 or names.dtype.kind not in "US":
                raise MotionReadError(f"{path}: 'joint_names' must be a list of strings")
            meta["joint_names"] = tuple(str(n) for n in names)
    return joints, meta


def _array(path: Path, joints: np.ndarray) -> np.ndarray:
    if joints.dtype.kind not in "fiu" or joints.ndim != 3 or joints.shape[2] != 3:
        raise MotionReadError(f"{path}: joint positions must be a numeric array (frames, joints, 3); got "
                              f"{joints.dtype} {joints.shape}")
    if joints.shape[0] < 2:
        raise MotionReadError(f"{path}: {joints.shape[0]} frame(s); a motion needs at least 2")
    arr = np.asarray(joints, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=(1, 2)))
    if bad.size:
        listed = ", ".join(map(str, bad[:5])) + (f" and {bad.size - 5} more" if bad.size > 5 else "")
        raise MotionReadError(f"{path}: {bad.size} frame(s) hold NaN or infinite positions (frames {listed})")
    return arr


def _columns(path: Path, count: int, names: tuple[str, ...] | None, opts: PositionOptions,
             joint_map: JointMap | None) -> tuple[str, dict[str, int]]:
    """The layout's name and the column of each SMPL joint (and hand) the file holds."""
    if opts.layout is not None:
        layout = LAYOUTS[opts.layout]
        if layout.count != count:
            raise MotionReadError(f"{path}: --layout {layout.name} has {layout.count} joints; the array has {count}")
    elif joint_map is not None and joint_map.joints:
        where = {key(n): i for i, n in enumerate(names or ())}
        columns = {}
        for src, dst in joint_map.joints.items():
            col = int(src) if src.strip().isdigit() else where.get(key(src))
            if col is None or not 0 <= col < count:
                raise MotionReadError(f"{path}: the joint map names '{src}', which is no column of this file "
                                      f"({count} joints{'' if names else ', no joint_names'})")
            columns[dst] = col
        return "joint-map", columns
    elif count in BY_COUNT:
        layout = LAYOUTS[BY_COUNT[count]]
    else:
        known = ", ".join(f"{n} ({lay.count})" for n, lay in LAYOUTS.items())
        raise MotionReadError(f"{path}: {count} joints match no known layout ({known}); pass --layout or a "
                              f"--joint-map in its positions form (joint names or column indices -> SMPL joints)")
    return layout.name, {j: i for i, j in enumerate(layout.joints) if j is not None}


def _spread(path: Path, pos: np.ndarray, present: np.ndarray) -> tuple[float, str]:
    """The largest per-bone std of measured bone lengths (m) and that bone; a zero-length bone is an error."""
    measured = [j for j in range(1, NUM_JOINTS) if present[j] and present[PARENTS[j]]]
    lengths = np.linalg.norm(pos[:, measured] - pos[:, PARENTS[measured]], axis=-1)
    median = frame_median(lengths)
    if (median < ZERO_BONE_M).any():
        j = measured[int(np.argmin(median))]
        raise MotionReadError(f"{path}: the bone {SMPL_JOINTS[PARENTS[j]]}-{SMPL_JOINTS[j]} has zero length "
                              f"(two keypoints in one place)")
    std = lengths.std(axis=0)
    j = measured[int(np.argmax(std))]
    return float(std.max()), f"{SMPL_JOINTS[PARENTS[j]]}-{SMPL_JOINTS[j]}"


def _at_rate(pos: np.ndarray, fps: float, rate: float) -> np.ndarray:
    """Positions (T, ...) at ``rate``: linear in time between the frames (``human.resample``'s times)."""
    times = source_times(len(pos), fps, rate)
    first = np.minimum(np.floor(times).astype(int), len(pos) - 2)
    w = (times - first).reshape(-1, *([1] * (pos.ndim - 1)))
    return (1.0 - w) * pos[first] + w * pos[first + 1]


def read_positions(path: str | Path, opts: PositionOptions = PositionOptions(), joint_map: JointMap | None = None,
                   rate: float | None = None) -> HumanMotion:
    """A joint-position file (module doc) as a :class:`HumanMotion` at ``rate`` (None: the file's). The
    skeleton is measured on the file's own frames; the positions are interpolated to the rate and then
    moved onto it, before the rotations are derived (cheaper than slerping them after).
    """
    path = Path(path)
    raw, meta = _read_file(path)
    arr = _array(path, raw)
    layout, columns = _columns(path, arr.shape[1], meta.get("joint_names"), opts, joint_map)
    missing = [SMPL_JOINTS[j] for j in CORE if SMPL_JOINTS[j] not in columns]
    if missing:
        raise MotionReadError(f"{path}: the {layout} layout leaves {', '.join(missing)} unmapped")
    assumed = []
    fps = opts.fps or meta.get("fps")
    if fps is None:
        fps = HUMANML3D_FPS
        assumed.append(f"{HUMANML3D_FPS:g} fps")
    up = opts.up_axis or meta.get("up_axis") or (joint_map.up_axis if joint_map is not None else None)
    if up is None:
        up = HUMANML3D_UP
        assumed.append("y up, facing +z, floor at y = 0")
    if assumed:
        _notice_once("defaults", f"{path} (and any other file that does not say): no "
                     f"{' or '.join(w for w, a in (('rate', 'fps'), ('axes', 'up')) if any(a in x for x in assumed))} "
                     f"given; assumed HumanML3D's: {', '.join(assumed)} (--input-fps and --up-axis, or the npz keys "
                     "fps and up_axis, set them)")
    scale = meta.get("unit_scale") or (joint_map.unit_scale if joint_map is not None else None) or 1.0
    world = (arr.reshape(-1, 3) @ file_axes(path, str(up)).T).reshape(arr.shape) * float(scale)
    index = {joint: JOINT_INDEX[joint] for joint in columns if joint in JOINT_INDEX}
    present = np.zeros(NUM_JOINTS, dtype=bool)
    present[list(index.values())] = True

    targets, sources = list(index.values()), [columns[joint] for joint in index]

    def smpl(points: np.ndarray) -> np.ndarray:
        out = np.full((points.shape[0], NUM_JOINTS, 3), np.nan)
        out[:, targets] = points[:, sources]
        return out

    spread, worst = _spread(path, smpl(world), present)
    noise = jitter(world[:, sources])
    world, window = smooth_jitter(world, float(fps), noise) if opts.denoise else (world, 0.0)
    pos = smpl(world)
    hands = np.stack([world[:, columns[h]] for h in HANDS], axis=1) if all(h in columns for h in HANDS) else None
    full = complete_joints(pos, present)
    lengths = frame_median(edge_lengths(full))  # the skeleton of the file's own frames
    if rate is not None and rate != fps:
        full, hands = (None if x is None else _at_rate(x, float(fps), rate) for x in (full, hands))
        fps = rate
    full = steady_lengths(full, lengths)
    offsets = skeleton(lengths)
    legs = offsets[[JOINT_INDEX[f"{s}_{b}"] for s in ("left", "right") for b in ("knee", "ankle")]]
    leg = float(np.linalg.norm(legs, axis=-1).sum() / 2)
    if not LEG_RANGE_M[0] <= leg <= LEG_RANGE_M[1]:
        raise MotionReadError(f"{path}: the legs measure {leg:.3g} m (hip to ankle) at unit_scale {scale:g}; "
                              "give the length unit (npz unit_scale or the joint map's, metres per file unit)")
    quats = local_quaternions(global_rotations(full, hands))
    source = PositionSource(layout=layout, assumed=tuple(assumed),
                            derived=tuple(SMPL_JOINTS[j] for j in np.flatnonzero(~present)),
                            bone_spread_m=spread, worst_bone=worst, jitter_m=noise, smoothed_s=window)
    return HumanMotion(fps=float(fps), root_pos=full[:, 0].copy(), quats=quats, offsets=offsets, source=str(path),
                       format=f"positions:{layout}", joints_present=tuple(SMPL_JOINTS[j] for j in np.flatnonzero(present)),
                       positions=source)
