"""`ikmr train PAIRS_DIR OUT_DIR`: kinematics-aware pretraining (a thin wrapper over train.pretrain)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.train.pretrain import PretrainConfig, pretrain


@app.command()
def train(
    pairs_dir: Path = typer.Argument(..., help="Output of `ikmr pairs` (index.jsonl + one npz per clip)."),
    out_dir: Path = typer.Argument(..., help="Where the checkpoint, its card, the resume state and the curve go."),
    minutes: float = typer.Option(None, "--minutes", help="Wall-clock budget; the schedule fits into it."),
    steps: int = typer.Option(PretrainConfig.steps, "--steps", help="Step budget."),
    resume: bool = typer.Option(True, "--resume/--no-resume", help="Continue from OUT_DIR's last checkpoint."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:N]."),
    holdout: list[str] = typer.Option([], "--holdout", metavar="FILE|ID[,...]", help="Held-out clip ids: files (one a line) or id,id,..."),
    batch: int = typer.Option(PretrainConfig.batch, "--batch", help="Windows per step."),
    seed: int = typer.Option(PretrainConfig.seed, "--seed"),
    name: str = typer.Option(PretrainConfig.name, "--name", help="Checkpoint name (<name>.safetensors/.json)."),
) -> None:
    """Train the IKMR network on paired clips (CPU or CUDA), resumable, with held-out validation."""
    cfg = PretrainConfig(name=name, steps=steps, minutes=minutes, batch=batch, seed=seed,
                         holdout=options.clip_ids(holdout), device=device)
    command = "ikmr " + shlex.join(sys.argv[1:])
    with reported():
        ckpt = pretrain(pairs_dir, out_dir, cfg, resume=resume, command=command)
    typer.echo(f"wrote {ckpt} and {ckpt.with_suffix('.json')}")
