"""The streaming dataset converter behind ``ikmr convert``.

ikmr method: background threads read, resample and featurise files (a bounded read-ahead); the main
thread cuts each clip into overlapping windows, packs windows from many clips into full batches, runs
the model, and hands a clip to a writer thread as soon as its last window is back (stitch, decode,
limits, ground, body poses, checks, every format, manifest record). Memory is bounded by the read-ahead,
one batch of windows and the writer backlog, whatever the dataset size. ik/direct: the teacher's
process pool retargets whole files; post and writing are the same.

Every output is renamed into place when complete and the file's manifest record is written after its
outputs, so a rerun after any interruption redoes exactly the files that have no record.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from functools import partial
from itertools import groupby
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ikmr_cli import __version__, paths
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.human.resample import resample
from ikmr_cli.io.atomic import TEMP_SUFFIX
from ikmr_cli.io.readers import NotAMotion, ReadOptions, find_motion_files
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import checkpoint_sha256, load_checkpoint
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.pipeline.manifest import Manifest, Record, options_hash
from ikmr_cli.pipeline.outputs import ClipWriter, output_paths
from ikmr_cli.pipeline.stitch import stitch
from ikmr_cli.pipeline.windows import Batch, WindowPacker, WindowSpec
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import clamp_to_limits, ground_aligned_arrays
from ikmr_cli.teacher import retarget_direct, retarget_ik
from ikmr_cli.teacher.parallel import ClipError, map_clips

METHODS = ("ikmr", "ik", "direct")
# Queued windows worth a model call of their own while the next file is still being read (batches
# of this size already run near the model's per-window speed on a CPU).
EARLY_WINDOWS = 64
DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


@dataclass(frozen=True)
class ConvertOptions:
    """What ``ikmr convert`` does; ``hashed`` are the options that change the outputs."""

    method: str = "ikmr"
    formats: tuple[str, ...] = ("npz",)
    checkpoint: Path = paths.DEFAULT_CHECKPOINT
    batch: int = 1024  # windows per model call
    device: str = "cpu"
    dtype: str = "float32"
    fps: float = 50.0  # rate of the BeyondMimic / holosoma exports
    window: int | None = None  # window length; default the checkpoint's
    check: bool = False
    overwrite: bool = False
    workers: int = 2  # reader threads (ikmr) or teacher processes (ik, direct)
    progress: bool = True
    read: ReadOptions = ReadOptions()  # --body-model, --joint-map, --asf

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r} (choose from {', '.join(METHODS)})")
        if self.dtype not in DTYPES:
            raise ValueError(f"unknown dtype {self.dtype!r} (choose from {', '.join(DTYPES)})")
        if self.batch < 1 or self.workers < 1:
            raise ValueError("batch and workers must be at least 1")

    def hashed(self) -> dict:
        keep = ("method", "formats", "dtype", "fps", "check", "window")
        return {k: v for k, v in asdict(self).items() if k in keep} | {"read": self.read.describe()}


@dataclass
class ConvertSummary:
    """Counts of a run and its records (failed ones carry the reason)."""

    ok: int = 0
    failed: int = 0
    skipped: int = 0
    frames: int = 0
    seconds: float = 0.0
    records: list[Record] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def table(self) -> str:
        rows = [("files ok", f"{self.ok}"), ("files failed", f"{self.failed}"), ("files skipped", f"{self.skipped}"),
                ("frames", f"{self.frames}"), ("wall time", f"{self.seconds:.2f} s"),
                ("frames/s", f"{self.frames_per_s:,.0f}")]
        return "\n".join(f"{k:<14}{v:>14}" for k, v in rows)


@dataclass(frozen=True)
class Job:
    """One source file: its path, its path under the source root, and its outputs under out_dir."""

    path: Path
    rel: Path
    outputs: dict[str, Path]


@dataclass
class _Run:
    """State shared by the threads of one run: manifest, summary, progress bar (under one lock)."""

    out_dir: Path
    opts: ConvertOptions
    checkpoint: str
    options: str
    kin: G1Kinematics
    manifest: Manifest
    summary: ConvertSummary
    bar: tqdm
    lock: threading.Lock = field(default_factory=threading.Lock)

    def record(self, rec: Record) -> None:
        self.manifest.append(rec)
        with self.lock:
            self.summary.records.append(rec)
            if rec.status == "ok":
                self.summary.ok += 1
                self.summary.frames += rec.frames
                self.bar.update(rec.frames)
            else:
                self.summary.failed += 1

    def fail(self, job: Job, error: str) -> None:
        self.record(Record(source=str(job.rel), status="failed", checkpoint=self.checkpoint,
                           options=self.options, error=error if str(job.path) in error else f"{job.path}: {error}"))

    def finish(self, job: Job, robot: RobotMotion) -> None:
        """Post-process one retargeted clip, write every format and its manifest record."""
        try:
            robot, arrays = ground_aligned_arrays(clamp_to_limits(robot, self.kin.spec), self.kin)
            checks = check_trajectory(robot).to_dict() if self.opts.check else None
            prov = {"source": str(job.path), "ikmr_version": __version__, "checkpoint_sha256": self.checkpoint}
            writer = ClipWriter(robot, self.kin, prov, export_fps=self.opts.fps, native=arrays)
            for fmt, rel in job.outputs.items():
                writer.write(fmt, self.out_dir / rel)
        except Exception as exc:  # noqa: BLE001 - one bad clip is reported, the rest convert
            self.fail(job, ClipError.from_exception(exc).message)
            return
        self.record(Record(source=str(job.rel), status="ok", frames=robot.num_frames,
                           seconds=robot.num_frames / robot.fps, outputs=[str(p) for p in job.outputs.values()],
                           checkpoint=self.checkpoint, options=self.options, checks=checks))


def remove_stale_temps(out_dir: Path) -> int:
    """Delete the temporary files (``.<name>.<random>.tmp``) that an interrupted run left in out_dir."""
    stale = [p for p in Path(out_dir).rglob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


def plan(src: Path, out_dir: Path, opts: ConvertOptions, manifest: Manifest, checkpoint: str,
         options: str) -> tuple[list[Job], int]:
    """The files to convert (mirrored output paths) and how many are skipped as already done."""
    src = Path(src)
    root = src if src.is_dir() else src.parent
    jobs, skipped = [], 0
    for path in find_motion_files(src):
        rel = path.relative_to(root)
        if not opts.overwrite and manifest.is_done(str(rel), checkpoint, options, out_dir):
            skipped += 1
            continue
        jobs.append(Job(path, rel, output_paths(rel, opts.formats)))
    return jobs, skipped


@dataclass
class _Clip:
    """A clip in flight: its resampled motion and the model's output windows as they come back."""

    job: Job
    motion: HumanMotion
    windows: np.ndarray  # (W, length, ROBOT_DIM)
    remaining: int


def _prepare(job: Job, fps: float, read: ReadOptions) -> tuple[HumanMotion, np.ndarray]:
    """Reader-thread work: read, resample to the model rate, human features."""
    motion = resample(read.read(job.path), fps)
    return motion, ft.human_features(motion)


class _Bounded:
    """A FIFO of futures of at most ``limit``: waits for the oldest before taking more."""

    def __init__(self, limit: int) -> None:
        self.limit, self.items = limit, deque()

    def push(self, fut: Future) -> None:
        self.items.append(fut)
        while len(self.items) > self.limit:
            self.items.popleft().result()

    def drain(self) -> None:
        while self.items:
            self.items.popleft().result()


def _run_ikmr(run: _Run, jobs: list[Job]) -> None:
    opts = run.opts
    model, card = load_checkpoint(opts.checkpoint, device=opts.device, dtype=DTYPES[opts.dtype])
    spec = WindowSpec(opts.window or int(card["window"]["length"]), int(card["window"]["overlap"]))
    fps = float(card["window"]["fps"])
    packer = WindowPacker(batch=opts.batch, spec=spec)
    clips: dict[Path, _Clip] = {}
    # Per-clip work is small: one torch thread each (OpenMP thread counts are per thread). The model runs
    # on its own thread with the cores the readers and writers leave (at least one): intra-op threads
    # spinning against busy cores cost more than they gain.
    single = {"initializer": torch.set_num_threads, "initargs": (1,)}
    model_threads = {"initializer": torch.set_num_threads,
                     "initargs": (max(1, torch.get_num_threads() - 2 * opts.workers),)}
    with ThreadPoolExecutor(opts.workers, thread_name_prefix="ikmr-read", **single) as readers, \
            ThreadPoolExecutor(opts.workers, thread_name_prefix="ikmr-write", **single) as writers, \
            ThreadPoolExecutor(1, thread_name_prefix="ikmr-model", **model_threads) as net:
        backlog = _Bounded(2 * opts.workers)
        ahead: deque[tuple[Job, Future]] = deque()
        todo = iter(jobs)

        def refill() -> None:
            for job in todo:
                ahead.append((job, readers.submit(_prepare, job, fps, opts.read)))
                if len(ahead) >= 2 * opts.workers:
                    return

        def infer(batch: Batch) -> None:
            yb = net.submit(_transfer, model, batch, opts.device, DTYPES[opts.dtype]).result()
            start = 0
            for key, group in groupby(batch.keys):  # a clip's windows are contiguous in a batch
                sel = slice(start, start + len(list(group)))
                start = sel.stop
                clip = clips[key]
                clip.windows[batch.index[sel]] = yb[sel]
                clip.remaining -= sel.stop - sel.start
                if clip.remaining == 0:
                    del clips[key]
                    backlog.push(writers.submit(_finish_ikmr, run, clip, spec, fps))

        refill()
        while ahead:
            job, fut = ahead.popleft()
            refill()
            while not fut.done() and packer.pending >= min(opts.batch, EARLY_WINDOWS):
                infer(packer.take())
            try:
                motion, xa = fut.result()
            except NotAMotion:
                with run.lock:
                    run.summary.skipped += 1
                continue
            except Exception as exc:  # noqa: BLE001 - reported by name, the rest convert
                run.fail(job, ClipError.from_exception(exc).message)
                continue
            n = packer.add(job.rel, xa, np.asarray(motion.offsets, dtype=np.float32))
            clips[job.rel] = _Clip(job, motion, np.empty((n, spec.length, ft.ROBOT_DIM), np.float32), n)
            for batch in packer.batches():
                infer(batch)
        for batch in packer.flush():
            infer(batch)
        backlog.drain()


@torch.inference_mode()
def _transfer(model: torch.nn.Module, batch: Batch, device: str, dtype: torch.dtype) -> np.ndarray:
    xa = torch.from_numpy(batch.xa).to(device=device, dtype=dtype, non_blocking=True)
    sa = torch.from_numpy(batch.sa).to(device=device, dtype=dtype, non_blocking=True)
    return model.transfer(xa, sa).float().cpu().numpy()


def _finish_ikmr(run: _Run, clip: _Clip, spec: WindowSpec, fps: float) -> None:
    """Writer-thread work: stitch the clip's windows, decode to a RobotMotion, post and write."""
    try:
        yb = stitch(clip.windows, clip.motion.num_frames, spec)
        robot = ft.decode_robot(yb, clip.motion, run.kin.spec, fps)
    except Exception as exc:  # noqa: BLE001
        run.fail(clip.job, ClipError.from_exception(exc).message)
        return
    run.finish(clip.job, robot)


def teacher_clip(path: Path, method: str, fps: float, read: ReadOptions = ReadOptions()) -> RobotMotion:
    """Process-pool work for ik/direct: read, resample to the model rate, retarget."""
    motion = resample(read.read(path), fps)
    return retarget_ik(motion) if method == "ik" else retarget_direct(motion)


def _run_teacher(run: _Run, jobs: list[Job]) -> None:
    by_path = {job.path: job for job in jobs}
    fn = partial(teacher_clip, method=run.opts.method, fps=ft.MODEL_FPS, read=run.opts.read)
    for path, result in map_clips(fn, list(by_path), workers=run.opts.workers, desc=run.opts.method):
        job = by_path[path]
        if isinstance(result, ClipError):
            run.fail(job, result.message)
        else:
            run.finish(job, result)


def convert_dataset(src: Path, out_dir: Path, opts: ConvertOptions = ConvertOptions(),
                    echo: Callable[[str], None] = print) -> ConvertSummary:
    """Convert every motion file under ``src`` into ``out_dir``; see the module docstring."""
    src, out_dir = Path(src), Path(out_dir)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out_dir)
    if opts.method == "ikmr" and not Path(opts.checkpoint).with_suffix(".safetensors").is_file():
        raise FileNotFoundError(f"{opts.checkpoint}: checkpoint not found (pass --checkpoint, or use --method ik)")
    checkpoint = checkpoint_sha256(opts.checkpoint) if opts.method == "ikmr" else opts.method
    options = options_hash(opts.hashed())
    manifest = Manifest(out_dir)
    jobs, skipped = plan(src, out_dir, opts, manifest, checkpoint, options)
    summary = ConvertSummary(skipped=skipped)
    start = time.perf_counter()
    with tqdm(total=None, unit="frame", unit_scale=True, disable=not opts.progress, desc="convert",
              dynamic_ncols=True) as bar:
        run = _Run(out_dir, opts, checkpoint, options, G1Kinematics(), manifest, summary, bar)
        if jobs:
            (_run_ikmr if opts.method == "ikmr" else _run_teacher)(run, jobs)
    summary.seconds = time.perf_counter() - start
    manifest.compact()
    echo(summary.table())
    return summary
