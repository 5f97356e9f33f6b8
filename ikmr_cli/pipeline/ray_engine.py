"""``ikmr convert --engine ray``: the converter's stages as Ray tasks and actors (docs/cluster.md).

The same functions as the local converter, placed on a cluster. On a CPU (``--device cpu``), as
locally: CPU task ``_convert`` runs ``work.convert_files`` on a group of files (``file_groups`` over
the cluster's CPUs) with its worker process's own copy of the network, end to end onto the shared
filesystem, and returns their manifest records; only paths and records travel. With ``--device cuda``
the network serves the CPU tasks from GPU actors:

- CPU task ``_prepare``: ``work.prepare`` (read, resample, features, root track, guard targets) and
  the clip's windows (``windows.cut_windows``); it returns a small head (window and frame counts, or
  why the file cannot be used) for the driver, and leaves the clip and its windows in the object store;
- ``ModelActor``s hold the network (one per GPU with ``--device cuda``): a call packs a group of clips'
  windows into batches of ``--batch`` (``infer.transfer_clips``) and returns
  each clip's output windows as its own object;
- CPU task ``_finish``: ``work.finish_windows`` over a group of clips (stitch, decode, limits,
  refinement, ground, guard and IK fallback, checks, every format, atomically) on the nodes, onto the
  shared filesystem; it returns the clips' manifest records.

The driver moves only references and small heads: it plans, bounds what is in flight, groups clips for
the model and for the finishing tasks (``finish_groups``) and alone appends the manifest records,
through the same ``RunState`` as the local converter, after each clip's outputs are in place. So a
driver killed at any moment leaves finished files with records, files without records that a rerun
redoes, and at most temporary files, which the rerun removes.
"""

from __future__ import annotations

from collections import deque
from contextlib import closing
from dataclasses import dataclass
from functools import cache, partial
from pathlib import Path
from typing import Any

import numpy as np
import ray
import torch

from ikmr_cli.cluster import cluster_cpus, get, map_clips_on
from ikmr_cli.errors import OutputError, UsageError
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.parallel import ClipFailure
from ikmr_cli.pipeline import work
from ikmr_cli.pipeline.engine import (
    DTYPES,
    EARLY_WINDOWS,
    READ_AHEAD,
    ConvertOptions,
    file_groups,
    file_size,
    teacher_clip,
)
from ikmr_cli.pipeline.infer import transfer_clips
from ikmr_cli.pipeline.manifest import Record
from ikmr_cli.pipeline.runstate import RunState
from ikmr_cli.pipeline.windows import WindowSpec, cut_windows
from ikmr_cli.robot.fk import G1Kinematics

# CPUs of the cluster per CPU model actor (without GPUs): one model thread runs ~40k frames/s, a worker
# core prepares and finishes ~2k (scripts/cluster_profile.py, docs/cluster.md), so one actor keeps up
# with ~20 worker cores; 16 leaves it a fifth idle.
CPUS_PER_CPU_ACTOR = 16
CALLS_PER_ACTOR = 2  # model calls in flight per actor: one running, one queued behind it


@cache
def _kin() -> G1Kinematics:
    """This worker process's robot kinematics (built once per process)."""
    return G1Kinematics()


@ray.remote(num_returns=3)
def _prepare(settings: work.ClipSettings, path: Path, spec: WindowSpec) -> tuple[Any, Any, Any]:
    work.configure(settings, _kin())
    clip = work.prepare(path)
    if isinstance(clip, ClipFailure):
        return clip, None, None
    wins = cut_windows(clip.xa, spec)
    return (wins.shape[0], clip.num_frames), clip, (wins, clip.root.static)


@ray.remote
def _finish(settings: work.ClipSettings, spec: WindowSpec, jobs: list[work.Job], *parts: Any) -> list[Record]:
    """``parts``: each clip's ``ClipInput`` and output windows, in turn."""
    work.configure(settings, _kin())
    return work.finish_windows(list(zip(jobs, parts[::2], parts[1::2], strict=True)), spec)


@cache
def _network(checkpoint: Path, dtype: str) -> torch.nn.Module:
    """This worker process's network on its CPU (loaded once per process)."""
    return load_checkpoint(checkpoint, device="cpu", dtype=DTYPES[dtype])[0]


@ray.remote
def _load(checkpoint: Path, dtype: str) -> None:
    """Load the network once before the run: a checkpoint a node cannot read is one error at the driver."""
    _network(checkpoint, dtype)


@ray.remote
def _convert(settings: work.ClipSettings, spec: WindowSpec, batch: int, checkpoint: Path, dtype: str,
             jobs: list[work.Job]) -> list[Record | ClipFailure]:
    work.configure(settings, _kin(), _network(checkpoint, dtype))
    return work.convert_files(jobs, spec, batch)


def _run_groups(run: RunState, opts: ConvertOptions, jobs: list[work.Job], spec: WindowSpec) -> None:
    """CPU: groups of files as ``_convert`` tasks, at most two per CPU of the cluster in flight."""
    cpus = cluster_cpus(ray)
    get(ray, _load.remote(opts.checkpoint, opts.dtype))
    settings = ray.put(run.settings)
    running: dict[Any, list[work.Job]] = {}

    def take_one() -> None:
        ref = ray.wait(list(running), num_returns=1)[0][0]
        run.collect(running.pop(ref), partial(get, ray, ref))

    for group in file_groups(jobs, [file_size(job.path) for job in jobs], cpus):
        if run.stopped is not None:
            break
        running[_convert.remote(settings, spec, opts.batch, opts.checkpoint, opts.dtype, group)] = group
        while len(running) >= 2 * cpus:
            take_one()
    while running:
        take_one()


class ModelActor:
    """The network on its device; a call runs a group of clips' windows in batches of ``batch``."""

    def __init__(self, checkpoint: Path, device: str, dtype: str, batch: int, spec: WindowSpec) -> None:
        torch.set_num_threads(1)
        self.checkpoint, self.device, self.dtype, self.batch, self.spec = checkpoint, device, dtype, batch, spec
        self.model: torch.nn.Module | None = None

    def start(self) -> None:
        """Load the network (here, not in ``__init__``: a failure, e.g. a checkpoint this node cannot
        see, reaches the driver as its own one-line error; a restarted actor loads it again)."""
        if self.model is None:
            self.model, _ = load_checkpoint(self.checkpoint, device=self.device, dtype=DTYPES[self.dtype])

    def transfer(self, *clips: tuple[np.ndarray, np.ndarray]) -> np.ndarray | tuple[np.ndarray, ...]:
        """Each clip's (windows, skeleton) in, each clip's output windows out (one object per clip)."""
        self.start()
        outs = transfer_clips(self.model, clips, self.spec, self.batch)
        return outs[0] if len(outs) == 1 else tuple(outs)


def _actors(opts: ConvertOptions, spec: WindowSpec, cpus: int) -> list[Any]:
    """The model actor pool: one per GPU of the cluster with ``--device cuda``, else one per
    ``CPUS_PER_CPU_ACTOR`` CPUs. An actor reserves no CPU (it waits between batches; its thread
    shares its node's cores, like the local converter's model thread)."""
    cuda = opts.device.startswith("cuda")
    gpus = int(ray.cluster_resources().get("GPU", 0))
    if cuda and not gpus:
        raise UsageError(f"--device {opts.device}: the Ray cluster has no GPU (use --device cpu)")
    n = gpus if cuda else max(1, round(cpus / CPUS_PER_CPU_ACTOR))
    actor = ray.remote(ModelActor).options(num_cpus=0, num_gpus=1 if cuda else 0, max_restarts=2,
                                           max_task_retries=2)
    actors = [actor.remote(opts.checkpoint, opts.device, opts.dtype, opts.batch, spec) for _ in range(n)]
    get(ray, [a.start.remote() for a in actors])
    return actors


@dataclass(frozen=True)
class _Ready:
    """A prepared clip waiting for the model: its job, sizes, and its objects in the store."""

    job: work.Job
    windows: int
    frames: int
    clip: Any  # ObjectRef of its ClipInput
    inputs: Any  # ObjectRef of (windows, skeleton)


def run_ikmr(run: RunState, opts: ConvertOptions, jobs: list[work.Job], spec: WindowSpec) -> None:
    """Convert ``jobs`` with the network on the connected cluster; records go to ``run``."""
    if opts.model_in_workers:
        _run_groups(run, opts, jobs, spec)
        return
    cpus = cluster_cpus(ray)
    settings = ray.put(run.settings)
    actors = _actors(opts, spec, cpus)
    calls = [0] * len(actors)  # model calls in flight per actor
    todo = iter(jobs)
    preparing: dict[Any, tuple[work.Job, Any, Any]] = {}  # head ref -> job, clip ref, inputs ref
    ready: deque[_Ready] = deque()
    modelling: dict[Any, tuple[int, list[_Ready], list[Any]]] = {}  # last output ref -> actor, clips, outputs
    finishing: dict[Any, list[work.Job]] = {}
    windows = {"ready": 0, "model": 0}
    exhausted = False

    def refill() -> None:
        nonlocal exhausted
        while (run.stopped is None and len(preparing) < READ_AHEAD * cpus and len(finishing) < 2 * cpus
               and sum(windows.values()) < CALLS_PER_ACTOR * opts.batch * len(actors)):
            job = next(todo, None)
            if job is None:
                exhausted = True
                return
            head, clip, inputs = _prepare.remote(settings, job.path, spec)
            preparing[head] = (job, clip, inputs)

    def dispatch() -> None:
        """Hand prepared clips to the least busy actor as the local converter does: at least
        ``EARLY_WINDOWS`` (up to a batch) of them, or what is left once the last clips are in."""
        while ready and run.stopped is None:
            i = min(range(len(actors)), key=calls.__getitem__)
            last = exhausted and not preparing
            if calls[i] >= CALLS_PER_ACTOR or not (last or windows["ready"] >= min(opts.batch, EARLY_WINDOWS)):
                return
            group, n = [], 0
            while ready and n < opts.batch:
                group.append(ready.popleft())
                n += group[-1].windows
            outs = actors[i].transfer.options(num_returns=len(group)).remote(*(c.inputs for c in group))
            outs = list(outs) if len(group) > 1 else [outs]
            modelling[outs[-1]] = (i, group, outs)
            calls[i] += 1
            windows["ready"] -= n
            windows["model"] += n

    def finish(i: int, group: list[_Ready], outs: list[Any]) -> None:
        calls[i] -= 1
        windows["model"] -= sum(c.windows for c in group)
        for part in work.finish_groups(list(zip(group, outs, strict=True)), [c.frames for c in group], cpus):
            refs = [ref for c, out in part for ref in (c.clip, out)]
            finishing[_finish.remote(settings, spec, [c.job for c, _ in part], *refs)] = [c.job for c, _ in part]

    def take(ref: Any) -> None:
        """One finished object: a prepared clip's head, a model call, or a finishing task's records."""
        if ref in preparing:
            job, clip, inputs = preparing.pop(ref)
            try:
                head = get(ray, ref)
            except Exception as exc:  # noqa: BLE001 - a lost worker or node fails its file only
                head = ClipFailure(f"worker process died: {ClipFailure.from_exception(exc).message}")
            if isinstance(head, ClipFailure):
                run.unprepared(job, head)
            else:
                ready.append(_Ready(job, *head, clip, inputs))
                windows["ready"] += head[0]
        elif ref in modelling:
            finish(*modelling.pop(ref))
        else:
            run.collect(finishing.pop(ref), partial(get, ray, ref))

    refill()
    while preparing or ready or modelling or finishing:
        if run.stopped is not None:  # the output side failed: only the clips being written still end
            for ref in preparing:
                ray.cancel(ref)
            preparing.clear()
            ready.clear()
            modelling.clear()
            if not finishing:
                break
        dispatch()
        waiting = [*preparing, *modelling, *finishing]
        done, rest = ray.wait(waiting, num_returns=1)
        if rest:  # and whatever else is done by now: one pass of the loop for all of them
            done += ray.wait(rest, num_returns=len(rest), timeout=0)[0]
        for ref in done:
            take(ref)
        refill()


def teacher_record(job: work.Job, method: str, settings: work.ClipSettings) -> Record:
    """Ray task of ``--method ik|direct``: retarget one file and write it (``write_clips``); its record."""
    try:
        robot = teacher_clip(job.path, method, ft.MODEL_FPS, settings.read)
    except Exception as exc:  # noqa: BLE001 - reported by name, the rest convert
        robot = ClipFailure.from_exception(exc)
    return work.write_clips([(job, robot)], settings, _kin())[0]


def run_teacher(run: RunState, opts: ConvertOptions, jobs: list[work.Job]) -> None:
    """Convert ``jobs`` with the IK teacher (or direct) as Ray tasks that also write; records go to ``run``."""
    fn = partial(teacher_record, method=opts.method, settings=run.settings)
    try:
        with closing(map_clips_on(opts.engine, fn, jobs, opts.workers, opts.method, opts.progress)) as clips:
            for job, result in clips:
                if isinstance(result, ClipFailure):
                    run.fail(job, result.message)
                else:
                    run.record(result)
                if run.stopped is not None:
                    return  # closing the map cancels the clips not yet done
    except OutputError as exc:
        run.stop(exc)
