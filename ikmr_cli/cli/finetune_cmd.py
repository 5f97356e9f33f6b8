"""``ikmr finetune CHECKPOINT PAIRS_DIR OUT_DIR``: physics-informed finetuning of the robot decoder."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.physics.curate import FilterCuration
from ikmr_cli.train.finetune import FinetuneConfig

C, F = FilterCuration(), FinetuneConfig()


@app.command()
def finetune(
    checkpoint: Path = typer.Argument(..., help="Pretrained checkpoint (.safetensors with its .json card)."),
    pairs_dir: Path = typer.Argument(..., help="The pairs it was trained on (output of `ikmr pairs`)."),
    out_dir: Path = typer.Argument(..., help="References, filtered targets, curation and the new checkpoint."),
    workers: int = typer.Option(F.workers, "--workers", min=1, help="Dynamics filter processes."),
    minutes: float = typer.Option(None, "--minutes", help="Wall-clock budget of the optimisation."),
    steps: int = typer.Option(F.steps, "--steps", min=1, help="Step budget of the optimisation."),
    batch: int = typer.Option(F.batch, "--batch", min=1, help="Windows per step."),
    lr: float = typer.Option(F.lr, "--lr", help="Base learning rate."),
    ee: float = typer.Option(F.ee, "--ee", min=0.0, help="Weight of the hand/foot FK loss (lambda_ee)."),
    holdout: list[str] = typer.Option([], "--holdout", metavar="FILE|ID[,...]", help="More clip ids never used: files or id,id,..."),
    device: str = typer.Option(F.device, "--device", help="auto, cpu or cuda[:N]."),
    name: str = typer.Option(F.name, "--name", help="Checkpoint name (<name>.safetensors/.json)."),
    seed: int = typer.Option(F.seed, "--seed"),
    resume: bool = typer.Option(True, "--resume/--no-resume", help="Continue from OUT_DIR's last save."),
    residual_bw_mean: float = typer.Option(
        C.residual_bw_mean, help="Drop: mean base residual the floor could not supply (body weights) above."
    ),
    deviation_cm_mean: float = typer.Option(
        C.deviation_cm_mean, help="Drop: mean key-body distance of the filtered from the unfiltered clip (cm) above."
    ),
) -> None:
    """Retarget the training clips with CHECKPOINT, run them through the dynamics filter, curate, and
    finetune D_B (E_A frozen) on the filtered targets with reconstruction + FK end-effector loss. Resumable."""
    from ikmr_cli.train.finetune import finetune as run

    thresholds = FilterCuration(residual_bw_mean=residual_bw_mean, deviation_cm_mean=deviation_cm_mean)
    cfg = FinetuneConfig(name=name, steps=steps, minutes=minutes, batch=batch, lr=lr, ee=ee, seed=seed,
                         workers=workers, holdout=options.clip_ids(holdout), device=device, thresholds=thresholds)
    with reported():
        result = run(checkpoint, pairs_dir, out_dir, cfg, resume=resume, command="ikmr " + shlex.join(sys.argv[1:]))
    for path, reason in result.filtering.failed:
        typer.echo(f"not filtered: {path}: {reason}", err=True)
    for record, why in result.curation.dropped:
        typer.echo(f"dropped {record['id']}: {'; '.join(why)}")
    typer.echo(result.curation.summary())
    typer.echo(f"wrote {result.checkpoint} and {result.checkpoint.with_suffix('.json')}")
