"""One entry point for every motion format: ``read_motion`` dispatches by suffix to its reader.

Readers raise :class:`MotionReadError` (one line naming the file and the reason) for bad input and
:class:`NotAMotion` for files that belong to a dataset but hold no motion (AMASS body-shape files),
which callers skip with a notice. Format readers are imported on first use.
"""

from __future__ import annotations

import errno
import os
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.human.skeleton import body_height
from ikmr_cli.io.positions import PositionOptions, is_positions_npz, read_positions
from ikmr_cli.io.read_errors import MotionReadError, NotAMotion, is_shape_file

SUPPORTED_SUFFIXES: tuple[str, ...] = (".npz", ".npy", ".bvh", ".amc")


@dataclass(frozen=True)
class ReadOptions:
    """Reader options a whole run shares (``--body-model``, ``--joint-map``, ``--asf``; for joint-position
    files ``--input-fps``, ``--up-axis``, ``--layout``); picklable."""

    body_model: Path | None = None
    joint_map: Path | None = None
    asf: Path | None = None
    positions: PositionOptions = PositionOptions()

    def read(self, path: str | Path, fps: float | None = None) -> HumanMotion:
        return read_motion(path, body_model=self.body_model, joint_map=self.joint_map, asf=self.asf, fps=fps,
                           positions=self.positions)

    def describe(self) -> dict[str, str | None]:
        """The options as strings (for manifests and option hashes; the positions settings where set)."""
        out = {k: None if v is None else str(v) for k, v in
               (("body_model", self.body_model), ("joint_map", self.joint_map), ("asf", self.asf))}
        return out | {f"positions_{k}": str(v) for k, v in asdict(self.positions).items() if v is not None}


def read_motion(path: str | Path, *, body_model: str | Path | None = None,
                joint_map: str | Path | None = None, asf: str | Path | None = None,
                fps: float | None = None, positions: PositionOptions = PositionOptions()) -> HumanMotion:
    """Read one motion file into a :class:`HumanMotion` on the SMPL 22-joint topology.

    ``body_model`` is the user's SMPL-H/SMPL-X model .npz (exact skeleton from betas);
    ``joint_map`` maps an unknown BVH/ASF rig, or a joint-position file's keypoints, to SMPL joints;
    ``asf`` is the skeleton of an .amc file; ``positions``: the settings of joint-position files
    (``io.positions``); ``fps``: the clip resampled to this rate (``human.resample``).
    """
    from ikmr_cli.human.resample import resample

    motion = without_reference_frames(_read(Path(path), body_model, joint_map, asf, fps, positions))
    return motion if fps is None or motion.fps == fps else resample(motion, fps)


# A leading frame whose root is this far from the next one, and REFERENCE_STEPS times the clip's median
# root step, is a reference (bind) pose the exporter put first, not motion: several CC3 re-exports of
# CMU clips start with the rig 2 m away (a jump of 120 m/s at 60 fps).
REFERENCE_JUMP_M = 0.25
REFERENCE_STEPS = 20.0


def without_reference_frames(motion: HumanMotion, max_frames: int = 2) -> HumanMotion:
    """The clip without up to ``max_frames`` leading reference-pose frames (a notice names each)."""
    steps = np.linalg.norm(np.diff(motion.root_pos, axis=0), axis=-1)
    if len(steps) < 2 * max_frames + 2:
        return motion
    typical = float(np.median(steps))
    drop = 0
    while drop < max_frames and steps[drop] > max(REFERENCE_JUMP_M, REFERENCE_STEPS * typical):
        drop += 1
    if not drop:
        return motion
    print(f"notice: {motion.source}: the first {drop} frame(s) are a reference pose {steps[0]:.2f} m from the "
          "motion; dropped", file=sys.stderr)
    return replace(motion, root_pos=motion.root_pos[drop:], quats=motion.quats[drop:])


def _read(path: Path, body_model: str | Path | None, joint_map: str | Path | None, asf: str | Path | None,
          fps: float | None, positions: PositionOptions) -> HumanMotion:
    if not path.is_file():
        raise MotionReadError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npy" or (suffix == ".npz" and not is_shape_file(path) and is_positions_npz(path)):
        from ikmr_cli.io.naming import as_joint_map

        return read_positions(path, positions, as_joint_map(joint_map), fps)
    if suffix == ".npz":
        from ikmr_cli.io.amass import read_amass

        return read_amass(path, body_model=body_model, fps=fps)
    if suffix == ".bvh":
        from ikmr_cli.io.bvh import read_bvh

        return read_bvh(path, joint_map=joint_map, body_model=body_model)
    if suffix == ".amc":
        from ikmr_cli.io.asf_amc import read_amc

        return read_amc(path, asf=asf, joint_map=joint_map, body_model=body_model)
    raise MotionReadError(f"{path}: unsupported file type '{path.suffix}' (supported: "
                          f"{', '.join(SUPPORTED_SUFFIXES)})")


@dataclass(frozen=True)
class MotionTree:
    """The motion files under a root, and the links in it that lead nowhere (path, reason)."""

    files: list[Path]
    broken: list[tuple[Path, str]]


def _broken_link(path: Path) -> str | None:
    """Why a link is unusable (dangling, a loop), or None when it is no link or leads somewhere."""
    if not path.is_symlink():
        return None
    try:
        path.stat()
    except FileNotFoundError:
        return f"dangling link (to {os.readlink(path)})"
    except OSError as exc:
        return "link loop" if exc.errno == errno.ELOOP else f"unusable link ({exc.strerror})"
    return None


def scan_motion_files(root: str | Path) -> MotionTree:
    """Motion files under ``root`` (recursively, sorted), skipping body-shape files; a file is kept as is.

    Linked directories are followed (datasets are often assembled from links), each real directory
    read once, so that a link back up the tree cannot loop. Links that lead nowhere (dangling, in a
    loop) are returned by name with the reason, for the caller to report."""
    root = Path(root)
    if not root.is_dir():
        return MotionTree([root], [])
    found, broken, seen = [], [], set()
    for folder, subdirs, names in os.walk(root, followlinks=True):
        real = os.path.realpath(folder)
        if real in seen:
            subdirs[:] = []
            loop = next((up for up in Path(folder).parents if os.path.realpath(up) == real), None)
            if loop is not None:  # not merely a second link to one folder: the tree would never end
                broken.append((Path(folder), f"link loop (back to {loop})"))
            continue
        seen.add(real)
        for path in (Path(folder) / n for n in names):
            reason = _broken_link(path)
            if reason is not None:
                broken.append((path, reason))
            elif path.suffix.lower() in SUPPORTED_SUFFIXES and path.is_file() and not is_shape_file(path):
                found.append(path)
    return MotionTree(sorted(found), sorted(broken))


@dataclass
class FileReport:
    """What ``ikmr inspect`` says about one file; ``error`` is None when the file read fine. For joint
    positions also the ``layout``, what was ``assumed`` (rate, axes), the ``derived`` joints and the
    bone-length spread (the largest per-bone std over the frames, cm, and that bone), the estimated
    keypoint jitter (cm) and the window of the filter that took it out (s, 0: none)."""

    path: str
    format: str | None = None
    frames: int | None = None
    fps: float | None = None
    duration_s: float | None = None
    body_height_m: float | None = None
    root_travel_m: float | None = None
    joints_present: list[str] | None = None
    layout: str | None = None
    assumed: list[str] | None = None
    derived: list[str] | None = None
    bone_spread_cm: float | None = None
    worst_bone: str | None = None
    jitter_cm: float | None = None
    smoothed_s: float | None = None
    notice: str | None = None
    error: str | None = None


def root_travel(motion: HumanMotion) -> float:
    """Horizontal path length (m) of the pelvis over the clip."""
    return float(np.linalg.norm(np.diff(motion.root_pos[:, :2], axis=0), axis=1).sum())


def inspect_file(path: str | Path, *, body_model: str | Path | None = None, joint_map: str | Path | None = None,
                 asf: str | Path | None = None, positions: PositionOptions = PositionOptions()) -> FileReport:
    """Read one file and summarise it; read errors and non-motions end up in the report, not raised."""
    try:
        motion = read_motion(path, body_model=body_model, joint_map=joint_map, asf=asf, positions=positions)
    except NotAMotion as note:
        return FileReport(path=str(path), notice=str(note))
    except MotionReadError as err:
        return FileReport(path=str(path), error=str(err))
    report = FileReport(path=str(path), format=motion.format, frames=motion.num_frames, fps=motion.fps,
                        duration_s=motion.duration_s, body_height_m=body_height(motion.offsets),
                        root_travel_m=root_travel(motion), joints_present=list(motion.joints_present))
    src = motion.positions
    if src is not None:
        report = replace(report, layout=src.layout, assumed=list(src.assumed), derived=list(src.derived),
                         bone_spread_cm=100 * src.bone_spread_m, worst_bone=src.worst_bone,
                         jitter_cm=100 * src.jitter_m, smoothed_s=src.smoothed_s)
    return report


def inspect_paths(paths: list[str | Path], *, body_model: str | Path | None = None,
                  joint_map: str | Path | None = None, asf: str | Path | None = None,
                  positions: PositionOptions = PositionOptions()) -> list[FileReport]:
    """Reports for files and for every motion file under directories (an empty directory is an error; a
    dangling link or a link loop is named in a notice)."""
    reports = []
    for path in map(Path, paths):
        tree = scan_motion_files(path)
        files = tree.files
        reports.extend(FileReport(path=str(link), notice=f"{link}: {reason}; skipped") for link, reason in tree.broken)
        if not files:
            reports.append(FileReport(path=str(path), error=f"{path}: no motion files "
                                      f"({', '.join(SUPPORTED_SUFFIXES)}) in this directory"))
        reports.extend(inspect_file(f, body_model=body_model, joint_map=joint_map, asf=asf, positions=positions)
                       for f in files)
    return reports
