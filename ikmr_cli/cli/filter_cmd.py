"""``ikmr filter``: make native trajectories dynamically feasible (floor forces, torque limits)."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli.app import app, reported
from ikmr_cli.errors import EXIT_FAILED
from ikmr_cli.physics.filter import FilterConfig

F = FilterConfig()


@app.command("filter")
def filter_(
    src: Path = typer.Argument(..., help="A native trajectory NPZ, or a folder of them (searched recursively)."),
    out: Path = typer.Argument(..., help="Output NPZ (for one file) or folder (same relative paths)."),
    workers: int = typer.Option(1, "--workers", min=1, help="Processes (one clip each at a time)."),
    kp: float = typer.Option(F.kp, help="Tracking stiffness toward the reference (1/s^2)."),
    kd: float = typer.Option(F.kd, help="Tracking damping (1/s)."),
    torque_scale: float = typer.Option(F.torque_scale, help="Allowed fraction of each motor's effort limit."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar over clips."),
) -> None:
    """Run the dynamics filter: per frame, one QP finds the accelerations and sole contact forces (friction
    pyramids, torque limits) that track the reference while the floor supplies the base wrench
    (docs/validate.md). Reruns skip clips already in OUT/filter.jsonl.

    Exit status 0 when every clip was filtered, 1 when some could not be (named, nothing written for
    them), 2 when SRC is missing.
    """
    from ikmr_cli.physics.filter_dataset import filter_paths

    cfg = FilterConfig(kp=kp, kd=kd, torque_scale=torque_scale)
    with reported():
        summary = filter_paths(src, out, workers=workers, cfg=cfg, progress=progress)
    for rec in summary.records:
        typer.echo(
            f"{rec['source']}: residual {rec['residual_bw_mean']:.4f} BW mean, deviation "
            f"{rec['deviation_cm_mean']:.1f} cm mean ({rec['deviation_cm_max']:.1f} max), "
            f"{rec['frames_per_s']:.0f} frames/s"
        )
    for path, reason in summary.failed:
        typer.echo(f"failed: {path}: {reason}", err=True)
    typer.echo(
        f"filter: {len(summary.records)} clips, {summary.frames} frames in {summary.seconds:.1f} s "
        f"({summary.frames_per_s:.0f} frames/s), {summary.skipped} skipped, {len(summary.failed)} failed"
    )
    if summary.failed:
        raise typer.Exit(EXIT_FAILED)
