"""``ikmr bench``: model-only, end-to-end and IK-baseline throughput on this machine, with the ratios."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ikmr_cli import paths
from ikmr_cli.cli.app import app, reported
from ikmr_cli.pipeline.bench import BenchOptions, run_bench


def _stages(r: dict) -> str:
    """Where the time goes: one core's microseconds per output frame in each stage, their sum."""
    us = r["stages_us_per_frame"]
    return (f"{', '.join(f'{k} {v:.1f}' for k, v in us.items())} us of one core per frame; sum {sum(us.values()):.1f} "
            f"({r['stages_frames']} frames, one stage after another)")


def table(r: dict) -> str:
    rows = [
        ("model only", f"{r['model_fps']:,.0f} frames/s (batch {r['batch']} x {r['window']}; "
                       f"{r['model_fps_effective']:,.0f} new frames/s after overlap)"),
        ("end to end", f"{r['end_to_end_fps']:,.0f} frames/s, median of "
                       f"{', '.join(f'{x:,.0f}' for x in r['end_to_end_fps_runs'])} ({r['end_to_end_files']} files, "
                       f"{r['end_to_end_frames']} frames, {r['source_minutes']:.1f} min of motion)"),
        ("stages", _stages(r)),
        ("per frame", f"end to end {r['end_to_end_core_us_per_frame']:.1f} us of a core (wall time x busy cores), "
                      f"IK baseline {r['ik_us_per_frame']:,.0f} us"),
        ("IK baseline", f"{r['ik_fps']:,.0f} frames/s ({r['ik_note']})"),
        ("ratio", f"end to end {r['ratio_end_to_end']:.1f}x IK, model only {r['ratio_model']:.1f}x IK"),
        ("seam jerk", f"{r['seam_jerk_ratio']:.3f} blended (overlap {r['overlap']}), "
                      f"{r['seam_jerk_ratio_no_blend']:.3f} hard cut ({r['seam_clips']} clips)"),
        ("peak memory", f"{r['peak_rss_mb']:,.0f} MB (end to end {r['end_to_end_peak_rss_mb']:,.0f} MB; RSS of "
                        "this process + workers x the largest worker's)"),
        ("device", f"{r['device']} {r['dtype']}, {r['cpu_threads']} torch threads, {r['cpus']} CPUs"),
    ]
    if "key_body_vs_fp32_cm_mean" in r:
        rows.append(("vs float32", f"key bodies move {r['key_body_vs_fp32_cm_mean']:.3f} cm mean, "
                                   f"{r['key_body_vs_fp32_cm_max']:.3f} cm max"))
    return "\n".join(f"{k:<12}{v}" for k, v in rows)


@app.command()
def bench(
    batch: int = typer.Option(4096, "--batch", help="Windows per model call."),
    window: int = typer.Option(64, "--window", help="Window length (frames at the model rate)."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda."),
    dtype: str = typer.Option("float32", "--dtype", help="float32 or bfloat16."),
    clips: int = typer.Option(440, "--clips", help="Generated clips for the end-to-end run (440 ~ 10x the "
                              "bundled dataset, ~90 min of motion; 44 ~ the bundled set)."),
    checkpoint: Path = typer.Option(paths.DEFAULT_CHECKPOINT, "--checkpoint", help="Model checkpoint."),
    workers: int = typer.Option(2, "--workers", help="Worker processes of the converter."),
    repeats: int = typer.Option(3, "--repeats", help="End-to-end runs; the median is reported."),
    refine: bool = typer.Option(True, "--refine/--no-refine",
                                help="End to end with the converter's refinement stage (the default) or without."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Throughput of the model, of `ikmr convert`, and of the IK baseline, measured in the same run."""
    with reported():
        result = run_bench(BenchOptions(batch=batch, window=window, device=device, dtype=dtype, clips=clips,
                                        checkpoint=checkpoint, workers=workers, e2e_repeats=repeats,
                                        refine=refine))
    typer.echo(json.dumps(result) if as_json else table(result))
