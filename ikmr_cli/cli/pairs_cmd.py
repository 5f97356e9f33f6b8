"""``ikmr pairs``: label a motion dataset with the IK teacher (the paired training set)."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.cluster import Engine
from ikmr_cli.errors import EXIT_FAILED
from ikmr_cli.model.features import MODEL_FPS
from ikmr_cli.teacher.pairs import build_pairs


@app.command()
def pairs(
    src_dir: Path = typer.Argument(..., help="Motion dataset folder (AMASS npz, BVH, ...), searched recursively."),
    out_dir: Path = typer.Argument(..., help="Where the pairs go (<clip_id>.npz + index.jsonl)."),
    workers: int = typer.Option(1, "--workers", min=1, help="Processes (one clip each at a time)."),
    fps: float = typer.Option(MODEL_FPS, "--fps", min=1.0, help="Rate the pairs are stored at."),
    limit: int | None = typer.Option(None, "--limit", min=1, help="Label at most this many new clips."),
    body_model: Path | None = options.BODY_MODEL,
    joint_map: Path | None = options.JOINT_MAP,
    asf: Path | None = options.ASF,
    input_fps: float | None = options.INPUT_FPS,
    up_axis: str | None = options.UP_AXIS,
    layout: str | None = options.LAYOUT,
    engine: str = options.ENGINE,
    ray_address: str | None = options.RAY_ADDRESS,
) -> None:
    """Run the IK teacher over a dataset; reruns skip clips already in OUT_DIR/index.jsonl."""
    with reported():
        summary = build_pairs(src_dir, out_dir, workers=workers, fps=fps, limit=limit,
                              read=options.read_options(
                                  body_model, joint_map, asf, options.position_options(input_fps, up_axis, layout)), engine=Engine(engine, ray_address))
    for path, reason in summary.broken:
        typer.echo(f"skipped: {path}: {reason}", err=True)
    for path, reason in summary.failed:
        typer.echo(f"failed: {path}: {reason}", err=True)
    if summary.other_teacher:
        typer.echo(f"note: {summary.other_teacher} clips already in {out_dir} were labelled by a teacher with other "
                   "settings (their index lines' \"teacher\"); they are kept. Write to a new OUT_DIR to relabel them.",
                   err=True)
    typer.echo(
        f"pairs: {summary.clips} clips, {summary.frames} frames in {summary.seconds:.1f} s "
        f"({summary.frames_per_s:.0f} frames/s), {summary.skipped + len(summary.broken)} skipped, {len(summary.failed)} failed"
    )
    if summary.failed:
        raise typer.Exit(EXIT_FAILED)
