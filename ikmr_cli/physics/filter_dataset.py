"""``ikmr filter``: native trajectories through the dynamics filter, one process per clip at a time.

A file goes to a file; a folder's native NPZ files go to the same relative paths under the output folder,
each written atomically, with one line of figures per clip in ``OUT_DIR/filter.jsonl`` (a rerun skips the
clips already there). A clip the filter cannot follow (the robot would fall) is named with the frame and
written nowhere: the caller keeps the unfiltered trajectory.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ikmr_cli.errors import InputNotFound
from ikmr_cli.files import append_jsonl, read_jsonl
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.parallel import ClipFailure, IndexedRun, map_clips
from ikmr_cli.physics.filter import DynamicsFilter, FilterConfig, FilterResult
from ikmr_cli.physics.validate import is_native_npz
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses

INDEX = "filter.jsonl"


@dataclass(frozen=True)
class FilterJob:
    """One native trajectory to filter and where the result goes."""

    path: Path
    out: Path
    cfg: FilterConfig
    clip_id: str  # the path under the input folder, without .npz (the file name for one file)
    root: Path  # the output folder (filter.jsonl's); records name files relative to it


@lru_cache(maxsize=2)
def _workspace(cfg: FilterConfig) -> tuple[DynamicsFilter, G1Kinematics]:
    return DynamicsFilter(cfg), G1Kinematics()


def deviation_cm(reference: RobotMotion, filtered: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """(T,) mean distance (cm) between the bodies of two trajectories, frame by frame."""
    a, _ = body_poses(reference, kin)
    b, _ = body_poses(filtered, kin)
    return np.linalg.norm(a - b, axis=-1).mean(axis=1) * 100.0


def filter_motion(reference: RobotMotion, cfg: FilterConfig = FilterConfig()) -> tuple[FilterResult, dict]:
    """Filter one trajectory; returns the result and its figures (residual, deviation, speed)."""
    flt, kin = _workspace(cfg)
    result = flt.filter(reference)
    dev = deviation_cm(reference, result.motion, kin)
    return result, {**result.stats(), "deviation_cm_mean": float(dev.mean()), "deviation_cm_max": float(dev.max())}


def filter_clip(job: FilterJob) -> dict:
    """Filter one native file and write the result atomically; returns its index record."""
    reference, provenance = read_native(job.path)
    result, figures = filter_motion(reference, job.cfg)
    provenance = {**provenance, "filtered_from": str(job.path), "dynamics_filter": "qp-v1"}
    write_native(job.out, result.motion, provenance=provenance, kin=_workspace(job.cfg)[1])
    return {"id": job.clip_id, "source": str(job.path), "file": job.out.relative_to(job.root).as_posix(), **figures}


def _jobs(src: Path, out: Path, cfg: FilterConfig) -> list[FilterJob]:
    if src.is_file():
        target = out if out.suffix == ".npz" else out / src.name
        return [FilterJob(src, target, cfg, src.stem, target.parent)]
    if not src.is_dir():
        raise InputNotFound(f"{src}: no such file or directory")
    files = [p for p in sorted(src.rglob("*.npz")) if out.resolve() not in p.resolve().parents and is_native_npz(p)]
    return [FilterJob(p, out / p.relative_to(src), cfg, p.relative_to(src).with_suffix("").as_posix(), out)
            for p in files]


def filter_paths(src: str | Path, out: str | Path, workers: int = 1, cfg: FilterConfig = FilterConfig(),
                 progress: bool = True) -> IndexedRun:
    """Filter a native NPZ file (to ``out``, a file or a folder) or every one under a folder (into the
    folder ``out``, same relative paths; NPZ files of other formats there, such as exports, are left
    alone); ``out/filter.jsonl`` gets one record per clip, and a rerun skips the clips recorded there."""
    src, out = Path(src), Path(out)
    jobs = _jobs(src, out, cfg)
    index = (out.parent if out.suffix == ".npz" else out) / INDEX
    index.parent.mkdir(parents=True, exist_ok=True)
    done = {rec["source"] for _, rec in read_jsonl(index)} if index.exists() else set()
    summary = IndexedRun(skipped=sum(str(j.path) in done for j in jobs))
    todo = [j for j in jobs if str(j.path) not in done]
    for j in todo:
        j.out.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    for job, result in map_clips(filter_clip, todo, workers, desc="filter", progress=progress):
        if isinstance(result, ClipFailure):
            summary.failed.append((job.path, result.message))
            continue
        append_jsonl(index, result, fsync=True)
        summary.records.append(result)
    summary.seconds = time.perf_counter() - start
    return summary
