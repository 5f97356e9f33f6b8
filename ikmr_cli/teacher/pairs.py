"""Training pairs: every clip of a dataset through the IK teacher, stored as docs/architecture.md
"Training pairs" says (one npz per clip plus ``index.jsonl``), resumable and written atomically."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ikmr_cli.cluster import Engine, import_ray, map_clips_on
from ikmr_cli.errors import InputNotFound
from ikmr_cli.files import append_jsonl, open_npz, read_jsonl, save_npz
from ikmr_cli.io.readers import ReadOptions, scan_motion_files
from ikmr_cli.parallel import ClipFailure
from ikmr_cli.teacher.ik import ik_settings, retarget_ik

INDEX = "index.jsonl"


@dataclass(frozen=True)
class PairJob:
    """One source clip to label: where it is, its pair id, where the pair goes, at what rate."""

    path: Path
    clip_id: str
    out_dir: Path
    fps: float
    read: ReadOptions = ReadOptions()


@dataclass
class PairsSummary:
    """What a run did: clips and frames labelled, wall time, clips skipped (already done or not
    motions), links in the source tree that lead nowhere and failures, with their reasons."""

    clips: int = 0
    frames: int = 0
    seconds: float = 0.0
    skipped: int = 0
    other_teacher: int = 0  # clips already in the index, labelled by a teacher with other settings
    failed: list[tuple[Path, str]] = field(default_factory=list)
    broken: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def clip_id(path: Path, root: Path) -> str:
    """The pair's file stem: the path under ``root`` without suffix, folders joined by ``__``."""
    rel = path.relative_to(root) if root.is_dir() else Path(path.name)
    return "__".join(rel.with_suffix("").parts)


def is_synth(path: Path) -> bool:
    """A clip from the synthesiser: its path runs through a ``synth`` folder or its npz has ``ikmr_synth``."""
    if "/synth/" in path.resolve().as_posix():
        return True
    if path.suffix.lower() != ".npz":
        return False
    with open_npz(path) as data:
        return "ikmr_synth" in data


def finished_ids(out_dir: Path) -> set[str]:
    """Ids in ``index.jsonl`` whose npz exists (a line cut short by a crash is ignored)."""
    return set(finished_records(out_dir))


def finished_records(out_dir: Path) -> dict[str, dict]:
    """``finished_ids``' index records, by id."""
    index = out_dir / INDEX
    if not index.is_file():
        return {}
    return {rec["id"]: rec for _, rec in read_jsonl(index) if (out_dir / f"{rec['id']}.npz").is_file()}


def label_clip(job: PairJob) -> dict:
    """Read, resample, retarget and store one clip; returns its index record."""
    motion = job.read.read(job.path, job.fps)
    robot = retarget_ik(motion)
    save_npz(
        job.out_dir / f"{job.clip_id}.npz",
        {
            "fps": np.float64(job.fps),
            "source": np.str_(str(job.path)),
            "human_quats": motion.quats.astype(np.float32),
            "human_root_pos": motion.root_pos.astype(np.float32),
            "human_offsets": np.asarray(motion.offsets, dtype=np.float32),
            "robot_dof_pos": robot.dof_pos.astype(np.float32),
            "robot_root_pos": robot.root_pos.astype(np.float32),
            "robot_root_quat": robot.root_quat.astype(np.float32),
        },
    )
    return {
        "id": job.clip_id,
        "source": str(job.path),
        "frames": motion.num_frames,
        "fps": job.fps,
        "seconds": motion.num_frames / job.fps,
        "kind": "synth" if is_synth(job.path) else "real",
        "teacher": ik_settings(),
    }


def build_pairs(src: Path, out_dir: Path, *, fps: float, workers: int = 1, limit: int | None = None,
                read: ReadOptions = ReadOptions(), engine: Engine = Engine()) -> PairsSummary:
    """Label every motion file under ``src`` into ``out_dir`` at ``fps`` (the model rate, which the
    caller knows); clips already in the index are skipped. On ``engine`` ray each clip is a Ray task
    that writes its pair onto the shared filesystem (docs/cluster.md); the index is written here only."""
    src, out_dir = Path(src), Path(out_dir)
    if engine.ray:
        import_ray()  # without the extra: one line at once
    if not src.exists():
        raise InputNotFound(f"{src}: no such file or directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    tree = scan_motion_files(src)
    summary = PairsSummary(broken=tree.broken)
    done = finished_records(out_dir)
    teacher = ik_settings()
    summary.other_teacher = sum(rec.get("teacher") != teacher for rec in done.values())
    jobs = []
    for path in tree.files:
        cid = clip_id(path, src)
        if cid in done:
            summary.skipped += 1
        else:
            jobs.append(PairJob(path, cid, out_dir, fps, read))
    jobs = jobs[:limit] if limit is not None else jobs
    start = time.perf_counter()
    for job, result in map_clips_on(engine, label_clip, jobs, workers, desc="pairs"):
        if isinstance(result, ClipFailure):
            if result.skipped:
                summary.skipped += 1
            else:
                summary.failed.append((job.path, result.message))
            continue
        append_jsonl(out_dir / INDEX, result, fsync=True)
        summary.clips += 1
        summary.frames += result["frames"]
    summary.seconds = time.perf_counter() - start
    return summary
