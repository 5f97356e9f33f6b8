"""The streaming dataset converter behind ``ikmr convert``.

ikmr method on a CPU: each worker process (``pipeline.work``) converts a group of files end to end
(read, resample, features, windows packed across the group's clips into model calls of up to
``--batch`` windows on its own copy of the network, stitch, decode, limits, refinement, ground, body
poses, checks, every format) and sends back their records; the main process plans the groups
(``engine.file_groups``), hands them out, and writes the manifest. Nothing but paths and records
crosses between processes; memory is bounded by a group per worker. With ``--device cuda``, the
network runs in the main process instead: the workers read, resample and featurise files (a bounded
read-ahead); the main process packs windows from many clips into full batches, runs the model, and
hands a clip back to a worker as soon as its last window is back (stitch ... every format); memory
is bounded by the read-ahead, one batch of windows and the writer backlog, whatever the dataset size.
ik/direct: the teacher's process pool retargets whole files; post and writing are the same.

Every output is renamed into place when complete and the file's manifest record is written after its
outputs, so a rerun after any interruption redoes exactly the files that have no record.
``--engine ray`` runs the same stages as Ray tasks and actors (``pipeline.ray_engine``, docs/cluster.md);
planning, the manifest and the summary stay here. The options and what both engines share are in
``pipeline.engine``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ikmr_cli.cluster import import_ray, session
from ikmr_cli.errors import InputNotFound, OutputError
from ikmr_cli.files import TEMP_SUFFIX
from ikmr_cli.io.readers import SUPPORTED_SUFFIXES, scan_motion_files
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import (
    CheckpointError,
    check_card,
    checkpoint_sha256,
    feature_kind,
    load_checkpoint,
    read_card,
)
from ikmr_cli.parallel import ClipFailure, map_clips
from ikmr_cli.physics.filter import FilterConfig
from ikmr_cli.pipeline.engine import (
    DTYPES,
    EARLY_WINDOWS,
    READ_AHEAD,
    ConvertOptions,
    file_groups,
    file_size,
    teacher_clip,
)
from ikmr_cli.pipeline.infer import ClipInput, transfer_batch
from ikmr_cli.pipeline.manifest import Manifest, options_hash
from ikmr_cli.pipeline.outputs import output_paths
from ikmr_cli.pipeline.runstate import ConvertSummary, RunState
from ikmr_cli.pipeline.windows import Batch, WindowPacker, WindowSpec
from ikmr_cli.pipeline.work import (
    ClipSettings,
    Job,
    WorkerPool,
    convert_files,
    finish_groups,
    finish_windows,
    prepare,
    write_clips,
)
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine import RefineConfig


def remove_stale_temps(out_dir: Path) -> int:
    """Delete the temporary files (``.<name>.<random>.tmp``) that an interrupted run left in out_dir."""
    stale = [p for p in Path(out_dir).rglob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


def plan(src: Path, out_dir: Path, opts: ConvertOptions, manifest: Manifest, checkpoint: str,
         options: str) -> tuple[list[Job], int, list[tuple[Path, Path, str]]]:
    """The files to convert (mirrored output paths), how many are skipped as already done, and the
    links that lead nowhere (path, path under the source root, reason)."""
    src = Path(src)
    root = src if src.is_dir() else src.parent
    tree = scan_motion_files(src)
    if not tree.files:
        raise InputNotFound(f"{src}: no motion files ({', '.join(SUPPORTED_SUFFIXES)}) in this directory"
                            + "".join(f"; {path}: {why}" for path, why in tree.broken[:3]))
    broken = [(path, path.relative_to(root), why) for path, why in tree.broken]
    jobs, skipped = [], 0
    for path in tree.files:
        rel = path.relative_to(root)
        if not opts.overwrite and manifest.is_done(str(rel), checkpoint, options, out_dir):
            skipped += 1
            continue
        jobs.append(Job(path, rel, output_paths(rel, opts.formats)))
    return jobs, skipped, broken


def window_spec(card: dict, opts: ConvertOptions) -> WindowSpec:
    """The run's windows: ``--window`` or the checkpoint's length, the checkpoint's overlap."""
    return WindowSpec(opts.window or int(card["window"]["length"]), int(card["window"]["overlap"]))


@dataclass
class _Clip:
    """A clip in flight: its root track and the model's output windows as they come back."""

    job: Job
    input: ClipInput
    windows: np.ndarray  # (W, length, ROBOT_DIM)
    remaining: int


class _Bounded:
    """A FIFO of futures of at most ``limit``: waits for the oldest before taking more."""

    def __init__(self, limit: int) -> None:
        self.limit, self.items = limit, deque()

    def push(self, fut: Future) -> None:
        self.items.append(fut)
        while len(self.items) > self.limit:
            wait([self.items.popleft()])

    def drain(self) -> None:
        wait(self.items)
        self.items.clear()


def _run_groups(run: RunState, opts: ConvertOptions, jobs: list[Job], pool: WorkerPool, spec: WindowSpec) -> None:
    """CPU: groups of files to the workers, each converted there end to end (``work.convert_files``);
    at most two groups per worker are handed out at a time (a worker that dies fails its groups only,
    the next ones start a fresh pool)."""
    backlog = _Bounded(2 * opts.workers)
    for group in file_groups(jobs, [file_size(job.path) for job in jobs], opts.workers):
        if run.stopped is not None:
            break
        fut = pool.submit(convert_files, group, spec, opts.batch)
        fut.add_done_callback(run.recorder(group))
        backlog.push(fut)
    backlog.drain()


def _run_ikmr(run: RunState, opts: ConvertOptions, jobs: list[Job], pool: WorkerPool) -> None:
    """GPU: the workers prepare and finish clips, the network runs here, on batches packed across clips."""
    # The model runs on its own thread with the cores the worker processes leave (at least one): intra-op
    # threads spinning against busy cores cost more than they gain.
    model_threads = {"initializer": torch.set_num_threads,
                     "initargs": (max(1, torch.get_num_threads() - opts.workers),)}
    with ThreadPoolExecutor(1, thread_name_prefix="ikmr-model", **model_threads) as net:
        # Loaded after the workers are forked (before CUDA is initialised with --device cuda).
        model, card = load_checkpoint(opts.checkpoint, device=opts.device, dtype=DTYPES[opts.dtype])
        spec = window_spec(card, opts)
        packer = WindowPacker(batch=opts.batch, spec=spec)
        clips: dict[Path, _Clip] = {}
        backlog = _Bounded(2 * opts.workers)  # clips being written (touched by the model thread only)
        running: deque[Future] = deque()  # model batches: one running, at most one queued behind it
        ahead: deque[tuple[Job, Future]] = deque()
        todo = iter(jobs)

        def refill() -> None:
            for job in todo:
                ahead.append((job, pool.submit(prepare, job.path)))
                if len(ahead) >= READ_AHEAD * opts.workers:
                    return

        def run_batch(batch: Batch) -> None:
            """Model thread: one batch through the model; the clips it completes go to the workers in groups."""
            yb = transfer_batch(model, batch)
            done = []
            for key, sel in batch.parts():
                clip = clips[key]  # the main thread only adds clips, this thread alone removes them
                clip.windows[batch.index[sel]] = yb[sel]
                clip.remaining -= sel.stop - sel.start
                if clip.remaining == 0:
                    done.append(clips.pop(key))
            groups = finish_groups(done, [c.input.num_frames for c in done], opts.workers)
            for group in groups if run.stopped is None else ():
                fut = pool.submit(finish_windows, [(c.job, c.input, c.windows) for c in group], spec)
                fut.add_done_callback(run.recorder([c.job for c in group]))
                backlog.push(fut)

        def infer(batch: Batch) -> None:
            """Queue a batch for the model thread without waiting for it (bounded: two in flight)."""
            running.append(net.submit(run_batch, batch))
            while len(running) > 2 or running and running[0].done():
                running.popleft().result()

        refill()
        while ahead and run.stopped is None:
            job, fut = ahead.popleft()
            refill()
            while not fut.done() and packer.pending >= min(opts.batch, EARLY_WINDOWS):
                infer(packer.take())
            try:
                prepared = fut.result()
            except Exception as exc:  # noqa: BLE001 - a dead worker fails its file only
                prepared = ClipFailure(f"worker process died: {ClipFailure.from_exception(exc).message}")
            if isinstance(prepared, ClipFailure):
                run.unprepared(job, prepared)
                continue
            n = packer.add(job.rel, prepared.xa, prepared.root.static)
            clips[job.rel] = _Clip(job, prepared, np.empty((n, spec.length, ft.ROBOT_DIM), np.float32), n)
            for batch in packer.batches():
                infer(batch)
        if run.stopped is None:
            for batch in packer.flush():
                infer(batch)
        while running:
            running.popleft().result()
        backlog.drain()


def _run_teacher(run: RunState, opts: ConvertOptions, jobs: list[Job]) -> None:
    by_path = {job.path: job for job in jobs}
    fn = partial(teacher_clip, method=opts.method, fps=ft.MODEL_FPS, read=opts.read)
    clips = map_clips(fn, list(by_path), workers=opts.workers, desc=opts.method, progress=opts.progress)
    for path, result in clips:
        job = by_path[path]
        if isinstance(result, ClipFailure):
            run.fail(job, result.message)
            continue
        try:
            run.record(write_clips([(job, result)], run.settings, run.kin)[0])
        except OutputError as exc:
            run.stop(exc)
        if run.stopped is not None:
            clips.close()  # the clips not yet started are cancelled
            return


def convert_dataset(src: Path, out_dir: Path, opts: ConvertOptions = ConvertOptions(),
                    echo: Callable[[str], None] = print) -> ConvertSummary:
    """Convert every motion file under ``src`` into ``out_dir``; see the module docstring."""
    src, out_dir = Path(src), Path(out_dir)
    if opts.engine.ray:
        import_ray()  # without the extra: one line at once
    if not src.exists():
        raise InputNotFound(f"{src}: no such file or directory")
    if opts.method == "ikmr" and not Path(opts.checkpoint).with_suffix(".safetensors").is_file():
        raise CheckpointError(f"{opts.checkpoint}: checkpoint not found (pass --checkpoint, or use --method ik)")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(out_dir)
    except OSError as exc:
        raise OutputError(f"{out_dir}: cannot write ({exc.strerror or exc}); nothing converted") from exc
    checkpoint = checkpoint_sha256(opts.checkpoint) if opts.method == "ikmr" else opts.method
    options = options_hash(opts.hashed())
    manifest = Manifest(out_dir)
    jobs, skipped, broken = plan(src, out_dir, opts, manifest, checkpoint, options)
    summary = ConvertSummary(skipped=skipped)
    settings = ClipSettings(out_dir, checkpoint, options, export_fps=opts.fps, check=opts.check, read=opts.read,
                            fallback=opts.fallback, refine=RefineConfig() if opts.refine else None,
                            filter=FilterConfig() if opts.filter else None)
    card = None
    if opts.method == "ikmr":  # the workers need the card's feature kind and normalisation (the guard's)
        card = read_card(Path(opts.checkpoint).with_suffix(".safetensors"))
        check_card(card, Path(opts.checkpoint))
        settings = replace(settings, features=feature_kind(card), norm=ft.FeatureNorm.from_dict(card["normalisation"]))
    kin = G1Kinematics()
    start = time.perf_counter()
    with ExitStack() as stack:
        if jobs and opts.engine.ray:
            stack.enter_context(session(opts.engine, opts.workers))
        # ikmr: the workers are forked first, while this process runs no other thread (tqdm's monitor
        # and the model thread come after); on a CPU they inherit the network, loaded just before.
        local = bool(jobs) and opts.method == "ikmr" and not opts.engine.ray
        model = None
        if local and opts.model_in_workers:
            model = load_checkpoint(opts.checkpoint, device="cpu", dtype=DTYPES[opts.dtype])[0]
        pool = stack.enter_context(WorkerPool(opts.workers, settings, kin, model)) if local else None
        bar = stack.enter_context(tqdm(total=None, unit="frame", unit_scale=True, disable=not opts.progress,
                                       desc="convert", dynamic_ncols=True))
        run = RunState(settings, kin, manifest, summary, bar)
        for path, rel, why in broken:
            run.record(settings.skipped(path, rel, why))
        if jobs and opts.engine.ray:
            from ikmr_cli.pipeline import ray_engine  # imports ray: only with --engine ray

            if card is not None:
                ray_engine.run_ikmr(run, opts, jobs, window_spec(card, opts))
            else:
                ray_engine.run_teacher(run, opts, jobs)
        elif model is not None:
            _run_groups(run, opts, jobs, pool, window_spec(card, opts))
        elif pool is not None:
            _run_ikmr(run, opts, jobs, pool)
        elif jobs:
            _run_teacher(run, opts, jobs)
    summary.seconds = time.perf_counter() - start
    if run.stopped is None:
        try:
            manifest.compact()
        except OutputError as exc:
            run.stop(exc)
    if run.stopped is not None:
        done = summary.ok + skipped
        raise OutputError(f"{run.stopped}; {done} of {len(jobs) + skipped} files are done; "
                          "free space and rerun to resume")
    echo(summary.table())
    return summary
