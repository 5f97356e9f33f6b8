"""Per-clip work of ``ikmr convert`` and the worker processes that run it.

Two jobs per clip: ``prepare`` (read, resample to the model rate, human features) before the model,
and ``finish_windows`` (stitch, decode, limits, refine, ground, body poses, the guard, checks, every
format) after it, which takes a few clips per call (one refinement call for them; grounding, FK and
velocities clip by clip, so that no clip's output depends on the others of its call). Both run the
stages of the one inference path, ``pipeline.infer``. On a CPU, ``convert_files`` does both and the
model between them for a group of files in one worker (its own copy of the network, inherited when
forked, on the worker's one thread): only the files' paths go to a worker and only their small records
come back. With a GPU, the network runs in the converter's process instead and the clips travel. A clip the guard rejects is redone by the IK
teacher (``fallback`` "ik") and its record says so. With ``filter``, every clip (any method) goes through
the dynamics filter last; one it loses is written unfiltered and its record says why.
Both are many small numpy/torch calls whose Python glue holds the GIL, so threads kept only ~1.35 of
2 cores busy; worker processes keep ~1.75 busy. Workers are forked from the converter (a spawned
process would re-import torch, mujoco and scipy, ~2.5 s each), each with one torch thread, and get the
run's fixed settings once, when they start. Results travel back as small records; the main process
alone writes the manifest.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch

from ikmr_cli import __version__
from ikmr_cli.errors import OutputError
from ikmr_cli.human.skeleton import share_notice_gate
from ikmr_cli.io.exports import BEYONDMIMIC_FPS
from ikmr_cli.io.readers import ReadOptions
from ikmr_cli.model import features as ft
from ikmr_cli.parallel import ClipFailure
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.physics.filter import FilterConfig, FilterError
from ikmr_cli.physics.filter_dataset import filter_motion
from ikmr_cli.pipeline.guard import GuardConfig
from ikmr_cli.pipeline.infer import (
    ClipInput,
    Retargeted,
    decode_clip,
    finish_clips,
    prepare_clip,
    transfer_clips,
)
from ikmr_cli.pipeline.manifest import Record
from ikmr_cli.pipeline.outputs import ClipWriter
from ikmr_cli.pipeline.windows import WindowSpec, cut_windows
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import check_motion, clamp_to_limits, ground_aligned_arrays
from ikmr_cli.robot.refine import RefineConfig
from ikmr_cli.teacher import retarget_ik
from ikmr_cli.teacher.contact import motion_contacts

FALLBACKS = ("ik", "none")
# Most frames of finished clips a worker takes per call: their refinement runs as one call (its fixed
# per-call cost dominates at a few hundred frames per clip); grounding, FK and velocities run clip by clip.
FINISH_FRAMES = 2048
T = TypeVar("T")


@dataclass(frozen=True)
class Job:
    """One source file: its path, its path under the source root, and its outputs under out_dir."""

    path: Path
    rel: Path
    outputs: dict[str, Path]


@dataclass(frozen=True)
class ClipSettings:
    """What every clip of a run shares: where and how outputs are written, and what records say."""

    out_dir: Path
    checkpoint: str  # sha256 of the checkpoint, or the method name for ik/direct
    options: str  # options_hash of the run
    export_fps: float = BEYONDMIMIC_FPS
    check: bool = False
    read: ReadOptions = ReadOptions()
    fps: float = ft.MODEL_FPS  # the model rate
    features: str = ft.POSITIONS  # the checkpoint's human feature kind (ikmr)
    norm: ft.FeatureNorm | None = None  # the checkpoint's normalisation (ikmr: the guard's reference)
    guard: GuardConfig = GuardConfig()
    fallback: str = "ik"  # what a clip the guard rejects becomes: redone by IK, or "none" (kept, named)
    refine: RefineConfig | None = RefineConfig()  # the network output's refinement (None: off)
    filter: FilterConfig | None = None  # the dynamics filter on every clip before writing (None: off)

    def failed(self, job: Job, error: str) -> Record:
        """The record of a file that failed; the error names the file."""
        return Record(source=str(job.rel), status="failed", checkpoint=self.checkpoint, options=self.options,
                      error=error if str(job.path) in error else f"{job.path}: {error}")

    def skipped(self, path: Path, rel: Path, reason: str) -> Record:
        """The record of a source entry that is not converted (a link that leads nowhere), with why."""
        return Record(source=str(rel), status="skipped", checkpoint=self.checkpoint, options=self.options,
                      error=f"{path}: {reason}")


def write_clips(clips: Sequence[tuple[Job, RobotMotion | ClipFailure]], settings: ClipSettings,
                kin: G1Kinematics) -> list[Record]:
    """Post-process retargeted clips (limits, then ground and body poses clip by clip, checks) and write
    each in every format; a record per clip, in order. A clip that failed before (a ``ClipFailure``) or
    fails here is reported by name; the others are still written."""
    clips = [(job, _within_limits(robot, kin)) for job, robot in clips]
    try:
        posted = iter([ground_aligned_arrays([r], kin)[0] for _, r in clips if isinstance(r, RobotMotion)])
    except Exception as exc:  # noqa: BLE001 - not the data (every clip was checked): all are reported
        error = ClipFailure.from_exception(exc)
        clips = [(job, error) for job, _ in clips]
    return [settings.failed(job, robot.message) if isinstance(robot, ClipFailure)
            else _write(job, *next(posted), settings, kin) for job, robot in clips]


def _within_limits(robot: RobotMotion | ClipFailure, kin: G1Kinematics) -> RobotMotion | ClipFailure:
    """The clip clamped to the joint limits and checked (shapes, finite values), or why it cannot be."""
    if isinstance(robot, ClipFailure):
        return robot
    try:
        robot = clamp_to_limits(robot, kin.spec)
        check_motion(robot)
    except Exception as exc:  # noqa: BLE001
        return ClipFailure.from_exception(exc)
    return robot


def _filtered(job: Job, robot: RobotMotion, arrays: dict[str, np.ndarray] | None,
              cfg: FilterConfig) -> tuple[RobotMotion, dict[str, np.ndarray] | None, dict]:
    """The clip through the dynamics filter, with its figures; a clip the filter loses keeps its unfiltered
    trajectory, and the figures name why (the record carries them, the command reports them)."""
    try:
        result, figures = filter_motion(robot, cfg)
    except FilterError as exc:
        return robot, arrays, {"lost": f"{job.path}: {exc}"}
    return result.motion, None, figures


def _write(job: Job, robot: RobotMotion, arrays: dict[str, np.ndarray] | None, settings: ClipSettings,
           kin: G1Kinematics, guard: dict | None = None, fallback: str | None = None) -> Record:
    try:
        filtered = None
        if settings.filter is not None:
            robot, arrays, filtered = _filtered(job, robot, arrays, settings.filter)
        checks = check_trajectory(robot).to_dict() if settings.check else None
        prov = {"source": str(job.path), "ikmr_version": __version__, "checkpoint_sha256": settings.checkpoint}
        if fallback:
            prov["fallback"] = fallback
        writer = ClipWriter(robot, kin, prov, export_fps=settings.export_fps, native=arrays)
        for fmt, rel in job.outputs.items():
            writer.write(fmt, settings.out_dir / rel)
    except OutputError:
        raise  # the output side (a full disk): not this clip's fault, and the next one would fail alike
    except Exception as exc:  # noqa: BLE001 - one bad clip is reported, the rest convert
        return settings.failed(job, ClipFailure.from_exception(exc).message)
    return Record(source=str(job.rel), status="ok", frames=robot.num_frames, seconds=robot.num_frames / robot.fps,
                  outputs=[str(p) for p in job.outputs.values()], checkpoint=settings.checkpoint,
                  options=settings.options, checks=checks, guard=guard, fallback=fallback, filter=filtered)


def _write_guarded(job: Job, out: Retargeted, settings: ClipSettings, kin: G1Kinematics) -> Record:
    """Write the network's output, or, when the guard rejects it and ``fallback`` is "ik", the IK
    teacher's retarget of the same file (the record keeps the guard's report and says which)."""
    guard = out.guard.to_dict()
    if out.guard.ok or settings.fallback == "none":
        return _write(job, out.motion, out.arrays, settings, kin, guard)
    try:
        human = settings.read.read(job.path, settings.fps)
        robot = replace(clamp_to_limits(retarget_ik(human), kin.spec), contacts=motion_contacts(human))
        motion, arrays = ground_aligned_arrays([robot], kin)[0]
    except Exception as exc:  # noqa: BLE001
        return settings.failed(job, f"the guard rejected the network's output ({out.guard.reason}) and the IK "
                                    f"fallback failed: {ClipFailure.from_exception(exc).message}")
    return _write(job, motion, arrays, settings, kin, guard, fallback="ik")


PARENT_POLL_S = 0.5  # how often a worker checks that the converter is still there
# Set by ``configure``: once per forked worker process, by each Ray task (pipeline.ray_engine).
_settings: ClipSettings | None = None
_kin: G1Kinematics | None = None
_model: torch.nn.Module | None = None  # the network, for ``convert_files`` (CPU)


def configure(settings: ClipSettings, kin: G1Kinematics, model: torch.nn.Module | None = None) -> None:
    """Give this process the run's settings for ``prepare`` / ``finish_windows`` (and the network for
    ``convert_files``), with one torch thread (the processes are the parallelism): a forked worker at its
    start, a Ray task before its work."""
    global _settings, _kin, _model
    _settings, _kin, _model = settings, kin, model
    torch.set_num_threads(1)
    # What the process holds now (torch, mujoco, numba, the network: millions of objects) lives as long as
    # it does: the cycle collector leaves it alone. Each full collection walked it for ~0.4 s, about 5 % of
    # a worker's time over the benchmark's 440 clips.
    gc.freeze()


def _start_worker(settings: ClipSettings, kin: G1Kinematics, model: torch.nn.Module | None,
                  notice: _FirstCall | None = None) -> None:
    configure(settings, kin, model)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the converter's to handle: it stops the pool
    threading.Thread(target=_exit_with_converter, args=(multiprocessing.parent_process().pid,), daemon=True,
                     name="ikmr-watch-parent").start()
    if notice is not None:
        share_notice_gate(notice)


def _exit_with_converter(parent: int) -> None:
    """A worker ends when the converter is gone, even killed with SIGKILL (no time to stop its pool):
    forked workers hold their own copy of the task pipe, so they would wait on it forever."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


class _FirstCall:
    """True for the first call across the processes that inherit it (a flag in shared memory)."""

    def __init__(self, ctx: multiprocessing.context.BaseContext) -> None:
        self.flag = ctx.Value("b", 0)

    def __call__(self) -> bool:
        with self.flag.get_lock():
            first, self.flag.value = not self.flag.value, 1
        return first


def prepare(path: Path) -> ClipInput | ClipFailure:
    """Worker: read a file, resample it to the model rate; its features, root track and guard targets
    (``infer.prepare_clip``); or why it cannot be used (``skipped`` when it is no motion)."""
    try:
        return prepare_clip(_settings.read.read(path, _settings.fps), _settings.features)
    except Exception as exc:  # noqa: BLE001 - reported by name, the rest convert
        return ClipFailure.from_exception(exc)


def finish_groups(items: Sequence[T], frames: Sequence[int], workers: int) -> Iterator[list[T]]:
    """The clips one batch finished (``frames`` each), in groups for the workers: each group is closed
    once it holds the workers' even share of the frames, or ``FINISH_FRAMES`` if that is less (no
    worker is left idle at the end of a run)."""
    share = min(FINISH_FRAMES, -(-sum(frames) // workers))
    group, n = [], 0
    for item, f in zip(items, frames, strict=True):
        group.append(item)
        n += f
        if n >= share:
            yield group
            group, n = [], 0
    if group:
        yield group


Finished = tuple[Job, ClipInput, np.ndarray]  # a clip, its inputs, its output windows


def convert_files(jobs: Sequence[Job], spec: WindowSpec, batch: int) -> list[Record | ClipFailure]:
    """Worker, with the network (CPU): a group of files end to end: ``prepare`` each, their windows
    through this process's network (``transfer_clips``), ``finish_windows`` on them in groups of about
    ``FINISH_FRAMES`` frames. A record per file that was used or failed, in order; a file that holds no
    motion is its ``ClipFailure`` (skipped, no record). An output-side failure ends the group as in
    ``finish_windows`` (its ``OutputError`` carries the records before it)."""
    if _model is None:
        raise RuntimeError("convert_files needs a worker configured with the network")
    prepared = [(job, prepare(job.path)) for job in jobs]
    early: list[Record | ClipFailure] = [clip if clip.skipped else _settings.failed(job, clip.message)
                                         for job, clip in prepared if isinstance(clip, ClipFailure)]
    good = [(job, clip) for job, clip in prepared if isinstance(clip, ClipInput)]
    outs = transfer_clips(_model, [(cut_windows(c.xa, spec), c.root.static) for _, c in good], spec, batch)
    finished = [(job, clip, out) for (job, clip), out in zip(good, outs, strict=True)]
    records: list[Record | ClipFailure] = list(early)
    for group in finish_groups(finished, [c.num_frames for _, c, _ in finished], 1):
        try:
            records += finish_windows(group, spec)
        except OutputError as exc:
            exc.finished = (*records, *exc.finished)
            raise
    return records


def _decoded(windows: np.ndarray, clip: ClipInput, spec: WindowSpec) -> RobotMotion | ClipFailure:
    try:
        robot = decode_clip(windows, clip, spec, _kin)
    except Exception as exc:  # noqa: BLE001
        return ClipFailure.from_exception(exc)
    return _within_limits(robot, _kin)


def finish_windows(clips: Sequence[Finished], spec: WindowSpec) -> list[Record]:
    """Worker: stitch, decode, clamp, refine, ground and judge each clip (``infer``; batched over the
    group), then write it in every format (or its IK fallback); a record per clip, in order. A clip
    that cannot be decoded is reported by name and the rest of the group is written. An output-side
    failure ends the group: its ``OutputError`` carries the records of the clips written before it."""
    decoded = [(job, clip, _decoded(windows, clip, spec)) for job, clip, windows in clips]
    good = [(clip, robot) for _, clip, robot in decoded if isinstance(robot, RobotMotion)]
    try:
        done = iter(finish_clips([r for _, r in good], [c for c, _ in good], _settings.norm, _kin, _settings.guard,
                                 _settings.refine))
    except Exception as exc:  # noqa: BLE001 - not the data (every clip was checked): all are reported
        error = ClipFailure.from_exception(exc)
        decoded = [(job, clip, error) for job, clip, _ in decoded]
    records: list[Record] = []
    for job, _, robot in decoded:
        try:
            records.append(_settings.failed(job, robot.message) if isinstance(robot, ClipFailure)
                           else _write_guarded(job, next(done), _settings, _kin))
        except OutputError as exc:
            exc.finished = tuple(records)
            raise
    return records


class WorkerPool:
    """``workers`` forked processes running ``prepare`` / ``finish_windows``, or, given the network
    (``model``, on a CPU: each worker inherits it when forked), ``convert_files``.

    A worker that dies (a crash in native code) fails the clips it held, reported as such; the next
    submission starts a fresh pool, so the rest of the dataset still converts.
    """

    def __init__(self, workers: int, settings: ClipSettings, kin: G1Kinematics,
                 model: torch.nn.Module | None = None) -> None:
        self.workers, self.settings, self.kin, self.model = workers, settings, kin, model
        # fork where the platform has it (Linux); spawn elsewhere (slower to start, same results).
        self._ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        self._notice = _FirstCall(self._ctx)  # library notices (e.g. the skeleton's): once per run
        self._pool: ProcessPoolExecutor | None = None
        self._start()

    def _start(self) -> None:
        self._pool = ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_start_worker,
                                         initargs=(self.settings, self.kin, self.model, self._notice))
        # Fork every worker now, before the converter starts its own threads: with fork, the first
        # submission starts all of them (without waiting for them to come up).
        self._pool.submit(int)

    def submit(self, fn, *args) -> Future:
        try:
            return self._pool.submit(fn, *args)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._start()
            return self._pool.submit(fn, *args)

    def close(self, cancel: bool = False) -> None:
        """Stop the workers once their running clips are done (``cancel``: dropping the queued ones)."""
        self._pool.shutdown(wait=True, cancel_futures=cancel)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(cancel=exc_type is not None)  # Ctrl-C or an error: no new clip starts
