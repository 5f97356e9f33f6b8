"""Tracking a folder of native trajectories with the MuJoCo tracker: parallel, resumable.

Each ``<clip_id>.npz`` is written atomically with the simulated trajectory, then one line of tracking
stats per clip is appended (and fsynced) to ``OUT_DIR/index.jsonl`` (docs/tracker.md); a rerun skips
the clips already indexed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ikmr_cli.cluster import Engine, import_ray, map_clips_on
from ikmr_cli.errors import InputNotFound
from ikmr_cli.files import append_jsonl
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.parallel import ClipFailure, IndexedRun
from ikmr_cli.physics.tracker import TrackerConfig, track, tracker_for
from ikmr_cli.teacher.pairs import INDEX, clip_id, finished_ids


@dataclass(frozen=True)
class TrackJob:
    """One reference file to track, its clip id and where its output goes."""

    path: Path
    clip_id: str
    out_dir: Path
    cfg: TrackerConfig


def track_clip(job: TrackJob) -> dict:
    """Track one native trajectory file, write the simulated one atomically; returns its index record."""
    reference, provenance = read_native(job.path)
    result = track(reference, job.cfg)
    out = job.out_dir / f"{job.clip_id}.npz"
    provenance = {**provenance, "tracked_from": str(job.path), "tracker": "mujoco-pd"}
    write_native(out, result.motion, provenance=provenance, kin=tracker_for(job.cfg).kin)
    return {"id": job.clip_id, "file": out.name, "reference": str(job.path), **result.stats().to_dict()}


def track_dataset(
    in_dir: str | Path, out_dir: str | Path, workers: int = 1, cfg: TrackerConfig = TrackerConfig(),
    engine: Engine = Engine(),
) -> IndexedRun:
    """Track every native NPZ under ``in_dir`` into ``out_dir`` (``<clip_id>.npz`` plus one
    ``index.jsonl`` line of stats per clip, docs/tracker.md); clips already indexed are skipped. On
    ``engine`` ray, each clip is a Ray task (docs/cluster.md); the index is written here only."""
    in_dir, out_dir = Path(in_dir), Path(out_dir)
    if engine.ray:
        import_ray()  # without the extra: one line at once
    if not in_dir.is_dir():
        raise InputNotFound(f"{in_dir}: no such directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    done, summary, jobs = finished_ids(out_dir), IndexedRun(), []
    for path in sorted(in_dir.rglob("*.npz")):
        if out_dir.resolve() in path.resolve().parents:
            continue
        cid = clip_id(path, in_dir)
        if cid in done:
            summary.skipped += 1
        else:
            jobs.append(TrackJob(path, cid, out_dir, cfg))
    start = time.perf_counter()
    for job, result in map_clips_on(engine, track_clip, jobs, workers, desc="track"):
        if isinstance(result, ClipFailure):
            summary.failed.append((job.path, result.message))
            continue
        append_jsonl(out_dir / INDEX, result, fsync=True)
        summary.records.append(result)
    summary.seconds = time.perf_counter() - start
    return summary
