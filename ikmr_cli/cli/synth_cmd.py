"""``ikmr synth``: write a synthetic motion dataset (AMASS SMPL-H layout) for training, demos and tests."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.synth.dataset import DATASET, KINDS, synthesize_dataset


@app.command()
def synth(
    out_dir: Path = typer.Argument(..., help="Output folder; clips go to OUT_DIR/IKMRSynth/S<nn>/."),
    clips: int = typer.Option(24, "--clips", help="Number of clips."),
    seed: int = typer.Option(0, "--seed", help="Random seed: the same seed writes the same motions."),
    minutes: float = typer.Option(4.0, "--minutes", help="Total minutes of motion, shared by the clips."),
    kinds: list[str] = typer.Option([",".join(KINDS)], "--kinds", metavar="KIND[,...]",
                                    help="Motion kinds, repeated or comma-separated, dealt in turn."),
    fps: float = typer.Option(30.0, "--fps", help="Frame rate of the clips (30 or 60 are usual)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar over clips."),
) -> None:
    """Synthesise varied human motion (walks, runs, turns, reaches, kicks, squats, jumps, ...)."""
    with reported():
        summary = synthesize_dataset(out_dir, n_clips=clips, seed=seed, minutes=minutes,
                                     kinds=options.comma_list(kinds), fps=fps, progress=progress)
    kinds_line = ", ".join(f"{k} {n}" for k, n in sorted(summary.per_kind.items()))
    typer.echo(f"wrote {len(summary.files)} clips, {summary.frames} frames, {summary.seconds:.1f} s of motion "
               f"to {Path(out_dir) / DATASET} ({kinds_line})")
