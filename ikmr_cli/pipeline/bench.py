"""``ikmr bench``: throughput of the shipped model, of the whole converter, and of the IK baseline.

The figures, in one run on one machine:
- model-only: ``model.transfer`` on a batch of ``batch`` windows of ``window`` frames (frames through
  the network per second; ``model_fps_effective`` counts only the frames that are new after overlap);
- end to end: ``convert_dataset`` on a generated dataset (the synthesiser's AMASS-layout clips at
  120 fps, like captured data; by default ten times the bundled set, see ``BenchOptions.clips``): read,
  resample, infer, stitch, post, write native NPZ; output frames at the model rate per second of wall
  time, the median of ``e2e_repeats`` runs. The dataset is generated in a separate process, so that
  the converter runs as in a fresh ``ikmr convert`` process (its workers are forked from it);
- where the converter's time goes (``pipeline.stages``): read, features, model, decode, refine, post and
  write timed one after another on one core over the first ``stage_clips`` clips, in microseconds of
  one core per output frame, beside the end to end run's core-microseconds per frame (its wall time
  per frame times the cores it keeps busy: ``workers`` processes, which hold the network on a CPU,
  and with a GPU the model thread beside them; at most the machine's CPUs) and the IK baseline's;
- the IK baseline end to end (``convert --method ik``, one process, as optimisation retargeters are
  run and published) on ``ik_clips`` whole clips spread over the same dataset (IK is slow: a subset
  of the clips, said in the output).
Plus peak memory (this process's peak RSS plus ``workers`` times the largest worker's: an upper
bound, pages the forked workers share with it count twice), the seam jerk ratio of the model's output
with the default overlap blend and with a hard cut (no blending) on the same clips, and with
``--dtype bfloat16`` the key-body displacement against the float32 model.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ikmr_cli import metrics, paths
from ikmr_cli.errors import Failed, InputError
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.readers import read_motion, scan_motion_files
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import check_device, load_checkpoint
from ikmr_cli.pipeline.convert import convert_dataset
from ikmr_cli.pipeline.engine import DTYPES, ConvertOptions
from ikmr_cli.pipeline.stages import STAGES, stage_breakdown
from ikmr_cli.pipeline.stitch import stitch
from ikmr_cli.pipeline.windows import WindowSpec, cut_windows, window_starts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses
from ikmr_cli.robot.refine import RefineConfig
from ikmr_cli.synth.dataset import synthesize_dataset
from ikmr_cli.teacher.ik import ik_solver

BUNDLED_SECONDS_PER_CLIP = 12.3  # the real reference set (amass_like): 44 clips, about 9 minutes
SOURCE_FPS = 120.0  # the rate of the captured clips


@dataclass(frozen=True)
class BenchOptions:
    batch: int = 4096
    window: int = 64
    device: str = "cpu"
    dtype: str = "float32"
    # Generated clips: 440 ~ ten times the bundled dataset (~90 min of motion, the memory target's set; a
    # ~5 s conversion, timed over as long as the IK baseline is); 44 ~ the bundled set (~0.6 s, of which
    # ~0.15 s is start-up: forking the workers, loading the model, filling and draining the pipeline).
    clips: int = 440
    checkpoint: Path = paths.DEFAULT_CHECKPOINT
    repeats: int = 5
    e2e_repeats: int = 3
    ik_clips: int = 8
    seam_clips: int = 8
    stage_clips: int = 44  # clips of the per-stage breakdown (``pipeline.stages``): the bundled set's size
    workers: int = 2
    seed: int = 0
    refine: bool = True  # the converter's refinement stage (convert --refine/--no-refine)


def peak_rss_mb(workers: int = 0) -> float:
    """Peak resident memory (MB; Linux reports kB) of this process, plus ``workers`` times the largest
    finished child process's (the converter's workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return (own + workers * resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0


def _synthesize(out: Path, clips: int, seed: int) -> float:
    """Generate the bench dataset in a spawned process; returns its seconds of motion."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_synth_seconds, out, clips, seed).result()


def _synth_seconds(out: Path, clips: int, seed: int) -> float:
    return synthesize_dataset(out, n_clips=clips, seed=seed, fps=SOURCE_FPS,
                              minutes=clips * BUNDLED_SECONDS_PER_CLIP / 60.0).seconds


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


@torch.inference_mode()
def model_throughput(opts: BenchOptions, spec: WindowSpec) -> dict:
    """Median seconds of ``transfer`` on one batch, as frames/s (warm-up call excluded)."""
    model, _ = load_checkpoint(opts.checkpoint, device=opts.device, dtype=DTYPES[opts.dtype])
    gen = torch.Generator().manual_seed(opts.seed)
    xa = torch.randn(opts.batch, opts.window, ft.HUMAN_DIM, generator=gen)
    xa = (xa * model.std_a.float().cpu() + model.mean_a.float().cpu()).to(opts.device, DTYPES[opts.dtype])
    sa = torch.as_tensor(rest_offsets(), dtype=DTYPES[opts.dtype]).expand(opts.batch, -1, -1).to(opts.device)
    model.transfer(xa, sa)
    _sync(opts.device)
    times = []
    for _ in range(opts.repeats):
        start = time.perf_counter()
        model.transfer(xa, sa)
        _sync(opts.device)
        times.append(time.perf_counter() - start)
    sec = float(np.median(times))
    stride = opts.window - spec.overlap
    return {"model_fps": opts.batch * opts.window / sec, "model_fps_effective": opts.batch * stride / sec,
            "model_batch_s": sec}


def _key_body_cm(a: RobotMotion, b: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """Per-frame, per-key-body distance (cm) between two G1 clips."""
    idx = [kin.body_index(name) for name in kin.spec.key_bodies.values()]
    pa, pb = body_poses(a, kin)[0][:, idx], body_poses(b, kin)[0][:, idx]
    return 100.0 * np.linalg.norm(pa - pb, axis=-1)


@torch.inference_mode()
def output_quality(opts: BenchOptions, files: list[Path], spec: WindowSpec) -> dict:
    """Mean seam jerk ratio of the model's joint output over clips, blended and hard-cut; with bfloat16,
    also how far key bodies move against the float32 model (cm, mean and max over frames)."""
    model, card = load_checkpoint(opts.checkpoint, device=opts.device, dtype=DTYPES[opts.dtype])
    ref = load_checkpoint(opts.checkpoint, device=opts.device)[0] if opts.dtype != "float32" else None
    fps = float(card["window"]["fps"])
    kin = G1Kinematics()
    ratios: dict[str, list[float]] = {"blend": [], "hard": []}
    dist: list[np.ndarray] = []
    for path in files:
        motion = read_motion(path, fps=fps)
        n = motion.num_frames
        seams = window_starts(n, spec)[1:] + spec.overlap // 2
        if n < 4 * spec.length:
            continue
        root, feats = ft.human_inputs(motion)
        xa = torch.from_numpy(cut_windows(feats, spec)).to(opts.device)
        sa = torch.as_tensor(root.static, dtype=torch.float32).expand(len(xa), -1, -1).to(opts.device)
        yb = model.transfer(xa.to(DTYPES[opts.dtype]), sa.to(DTYPES[opts.dtype])).float().cpu().numpy()
        robot = {blend: ft.decode_robot(stitch(yb, n, spec, blend=blend), root, kin.spec, fps)
                 for blend in (True, False)}
        ratios["blend"].append(metrics.seam_jerk_ratio(robot[True].dof_pos, fps, seams.tolist(), spec.overlap))
        ratios["hard"].append(metrics.seam_jerk_ratio(robot[False].dof_pos, fps, seams.tolist(), spec.overlap))
        if ref is not None:
            y32 = ref.transfer(xa, sa).cpu().numpy()
            dist.append(_key_body_cm(robot[True], ft.decode_robot(stitch(y32, n, spec), root, kin.spec, fps), kin))
    if not ratios["blend"]:
        raise InputError(f"no clip is long enough (>= {4 * spec.length} frames) to measure seams")
    out = {"seam_jerk_ratio": float(np.mean(ratios["blend"])),
           "seam_jerk_ratio_no_blend": float(np.mean(ratios["hard"])), "seam_clips": len(ratios["blend"])}
    if dist:
        d = np.concatenate([x.ravel() for x in dist])
        out |= {"key_body_vs_fp32_cm_mean": float(d.mean()), "key_body_vs_fp32_cm_max": float(d.max())}
    return out


def run_bench(opts: BenchOptions, work_dir: Path | None = None) -> dict:
    """Every figure of ``ikmr bench`` as one dict (see the module docstring)."""
    check_device(opts.device)
    with tempfile.TemporaryDirectory(prefix="ikmr-bench-", dir=work_dir) as tmp:
        tmp = Path(tmp)
        seconds = _synthesize(tmp / "src", opts.clips, opts.seed)
        files = scan_motion_files(tmp / "src").files
        _, card = load_checkpoint(opts.checkpoint)
        spec = WindowSpec(opts.window, int(card["window"]["overlap"]))
        conv = ConvertOptions(checkpoint=opts.checkpoint, batch=opts.batch, device=opts.device, dtype=opts.dtype,
                              workers=opts.workers, progress=False, window=opts.window, refine=opts.refine)
        runs = [convert_dataset(tmp / "src", tmp / f"out{i}", conv, echo=lambda _: None)
                for i in range(max(1, opts.e2e_repeats))]
        failed = next((r for r in runs if r.failed), None)
        if failed is not None:
            raise Failed(f"end-to-end run failed on {failed.failed} generated clips: {failed.records[0].error}")
        e2e = sorted(runs, key=lambda r: r.frames_per_s)[len(runs) // 2]
        e2e_rss = peak_rss_mb(opts.workers)
        ik_solver()  # build the IK model and tasks before timing, as the model is loaded before
        for path in files[:: max(1, len(files) // opts.ik_clips)][: opts.ik_clips]:  # every kind of motion
            link = tmp / "ik_src" / path.relative_to(tmp / "src")
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(path)
        ik = convert_dataset(tmp / "ik_src", tmp / "ik_out", replace(conv, method="ik", workers=1),
                             echo=lambda _: None)
        model = model_throughput(opts, spec)
        seams = output_quality(opts, files[: opts.seam_clips], spec)
        stages = stage_breakdown(files[: opts.stage_clips], opts.checkpoint, tmp / "stages", batch=opts.batch,
                                 window=opts.window, device=opts.device, dtype=DTYPES[opts.dtype],
                                 refinement=RefineConfig() if opts.refine else None, workers=opts.workers)
    out = {
        **model,
        "end_to_end_fps": e2e.frames_per_s,
        "end_to_end_fps_runs": [r.frames_per_s for r in runs],
        "end_to_end_frames": e2e.frames,
        "end_to_end_files": e2e.ok,
        "source_minutes": seconds / 60.0,
        "ik_fps": ik.frames_per_s,
        "ik_frames": ik.frames,
        "ik_note": f"IK on {ik.ok} of the same clips (whole, spread over the set), one process",
        "ratio_end_to_end": e2e.frames_per_s / ik.frames_per_s if ik.frames_per_s else float("inf"),
        "ratio_model": model["model_fps"] / ik.frames_per_s if ik.frames_per_s else float("inf"),
        **seams,
        "stages_us_per_frame": {k: stages[k] for k in STAGES},
        "stages_frames": stages["frames"],
        "end_to_end_core_us_per_frame": 1e6 * min(os.cpu_count() or 1, opts.workers + (opts.device != "cpu"))
                                        / e2e.frames_per_s,
        "ik_us_per_frame": 1e6 / ik.frames_per_s if ik.frames_per_s else float("inf"),
        "refine": opts.refine,
        "end_to_end_peak_rss_mb": e2e_rss,
        "peak_rss_mb": peak_rss_mb(opts.workers),
        "batch": opts.batch,
        "window": opts.window,
        "overlap": spec.overlap,
        "device": opts.device if opts.device != "cuda" else f"cuda ({torch.cuda.get_device_name()})",
        "dtype": opts.dtype,
        "cpu_threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
    }
    return out
