"""`ikmr latent CHECKPOINT PAIRS_DIR --out PNG`: Pearson correlation of paired human/robot latents."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli.app import app, reported
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.model.latent import latent_correlation, plot_correlation, spread
from ikmr_cli.robot.g1 import load_spec
from ikmr_cli.train.dataset import load_pairs, read_index


@app.command()
def latent(
    checkpoint: Path = typer.Argument(..., help="Model checkpoint (.safetensors with its .json card)."),
    pairs_dir: Path = typer.Argument(..., help="Paired clips (output of `ikmr pairs`)."),
    out: Path = typer.Option(..., "--out", help="PNG of the correlation matrix."),
    clips: int = typer.Option(24, "--clips", help="How many paired clips (spread over the index)."),
) -> None:
    """Correlation matrix between the human and robot latents of N paired clips."""
    with reported():
        model, _ = load_checkpoint(checkpoint)
        ids = spread([str(e["id"]) for e in read_index(pairs_dir)], clips)
        report = latent_correlation(model, load_pairs(pairs_dir, load_spec(), ids))
        plot_correlation(report, out)
    typer.echo(report.summary())
    typer.echo(f"wrote {out}")
