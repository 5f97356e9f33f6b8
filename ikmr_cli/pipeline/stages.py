"""Where the converter's time goes: each stage of ``ikmr convert``'s default path timed on its own.

The stages run one after another in this process, on one torch thread (as in a converter worker and
on the model thread of a 2-core machine), over the same clips, with the converter's functions:

- ``read``: read the file and resample it to the model rate (``ReadOptions.read``);
- ``features``: features, root track, targets and contacts (``infer.prepare_clip``);
- ``model``: windows packed into batches and through the network (``infer.transfer_clips``);
- ``decode``: stitch, decode, limits (``infer.decode_clip``);
- ``refine``: ``robot.refine`` on the clips of one finish group (as a worker refines them);
- ``post``: the guard's grounded view, grounding, FK, velocities and the guard's verdict: what
  ``infer.finish_clips`` does besides the refinement (its time less the refinement's, timed alone on
  the same clips just before);
- ``write``: the native NPZ (``outputs.ClipWriter``).

Figures are microseconds of one core per output frame (at the model rate): this thread's CPU time
(user and system), so that other work on a shared machine slows them less than it does wall time.
Their sum against the end to end run's core-microseconds per frame shows what the stages leave out:
processes, pickling, waiting.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch

from ikmr_cli import __version__
from ikmr_cli.io.readers import ReadOptions
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import feature_kind, load_checkpoint
from ikmr_cli.pipeline.infer import decode_clip, finish_clips, prepare_clip, transfer_clips
from ikmr_cli.pipeline.outputs import ClipWriter
from ikmr_cli.pipeline.windows import WindowSpec, cut_windows
from ikmr_cli.pipeline.work import finish_groups
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine import RefineConfig, refine
from ikmr_cli.teacher.scaling import KEY_NAMES

STAGES = ("read", "features", "model", "decode", "refine", "post", "write")


@dataclass
class _Clock:
    """Seconds per stage, accumulated; ``last``: the latest stage's."""

    seconds: dict[str, float]
    last: float = 0.0

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.thread_time()
        yield
        self.last = time.thread_time() - start
        self.seconds[name] += self.last


def _each(clock: _Clock, name: str, fn: Callable, items: Sequence) -> list:
    with clock.stage(name):
        return [fn(x) for x in items]


@dataclass(frozen=True)
class _Run:
    """What every stage needs: the network and its settings, the kinematics."""

    model: torch.nn.Module
    spec: WindowSpec
    fps: float
    kind: str
    norm: ft.FeatureNorm
    kin: G1Kinematics
    batch: int
    workers: int
    refinement: RefineConfig | None


def stage_breakdown(files: Sequence[Path], checkpoint: Path, out_dir: Path, *, batch: int = 4096,
                    window: int | None = None, device: str = "cpu", dtype: torch.dtype = torch.float32,
                    refinement: RefineConfig | None = RefineConfig(), workers: int = 2) -> dict[str, float]:
    """Microseconds per output frame of every stage in ``STAGES`` (one core; ``refine`` 0 with
    ``refinement`` None) over ``files``, after one untimed pass over the first (start-up costs a run
    pays once: kernels chosen, caches filled), and ``frames``."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model, card = load_checkpoint(checkpoint, device=device, dtype=dtype)
        run = _Run(model, WindowSpec(window or int(card["window"]["length"]), int(card["window"]["overlap"])),
                   float(card["window"]["fps"]), feature_kind(card), ft.FeatureNorm.from_dict(card["normalisation"]),
                   G1Kinematics(), batch, workers, refinement)
        _timed(run, files[:1], out_dir, _Clock(dict.fromkeys(STAGES, 0.0)))
        gc.collect()
        gc.freeze()  # as a converter worker does (``work.configure``): no full collection lands in a stage
        clock = _Clock(dict.fromkeys(STAGES, 0.0))
        frames = _timed(run, files, out_dir, clock)
    finally:
        gc.unfreeze()
        torch.set_num_threads(threads)
    return {name: 1e6 * sec / frames for name, sec in clock.seconds.items()} | {"frames": frames}


@torch.inference_mode()
def _timed(run: _Run, files: Sequence[Path], out_dir: Path, clock: _Clock) -> int:
    """Every stage over ``files`` (their outputs in ``out_dir``), timed on ``clock``; returns the frames."""
    kin, spec = run.kin, run.spec
    motions = _each(clock, "read", lambda p: ReadOptions().read(p, run.fps), files)
    clips = _each(clock, "features", lambda m: prepare_clip(m, run.kind), motions)
    with clock.stage("model"):
        outs = transfer_clips(run.model, [(cut_windows(c.xa, spec), c.root.static) for c in clips], spec, run.batch)
    robots = _each(clock, "decode", lambda wc: decode_clip(*wc, spec, kin), list(zip(outs, clips, strict=True)))
    done = []
    for group in finish_groups(list(range(len(clips))), [c.num_frames for c in clips], run.workers):
        rs, cs = [robots[i] for i in group], [clips[i] for i in group]
        if run.refinement is not None:  # alone, then within the whole finish: post is the difference
            with clock.stage("refine"):
                refine(rs, [c.goals for c in cs], [c.planted for c in cs], KEY_NAMES, kin, run.refinement,
                       toes=[c.toes for c in cs])
            clock.seconds["post"] -= clock.last
        with clock.stage("post"):
            done += finish_clips(rs, cs, run.norm, kin, refinement=run.refinement)
    with clock.stage("write"):
        for path, out in zip(files, done, strict=True):
            prov = {"source": str(path), "ikmr_version": __version__, "checkpoint_sha256": "bench"}
            ClipWriter(out.motion, kin, prov, native=out.arrays).write("npz", out_dir / f"{path.stem}.npz")
    return sum(c.num_frames for c in clips)
