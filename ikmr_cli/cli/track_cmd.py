"""``ikmr track``: play native trajectories in MuJoCo (PD + bounded pelvis assist), optionally curate."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.cluster import Engine
from ikmr_cli.errors import EXIT_FAILED
from ikmr_cli.physics.curate import CurationThresholds
from ikmr_cli.physics.tracker import TrackerConfig

C = CurationThresholds()
T = TrackerConfig()


@app.command()
def track(
    in_dir: Path = typer.Argument(..., help="Folder of native trajectory NPZ files (searched recursively)."),
    out_dir: Path = typer.Argument(..., help="Where the simulated trajectories and index.jsonl go."),
    workers: int = typer.Option(1, "--workers", min=1, help="Processes (one clip each at a time)."),
    max_dt: float = typer.Option(T.max_dt, "--max-dt", min=1e-4, max=0.005, help="Largest physics step (s)."),
    max_force_bw: float = typer.Option(T.max_force_bw, help="Assist force bound, multiple of body weight."),
    max_torque: float = typer.Option(T.max_torque, help="Assist torque bound (N m)."),
    curate: bool = typer.Option(False, "--curate", help="Apply the thresholds, write OUT_DIR/curated.jsonl."),
    mean_force_bw: float = typer.Option(C.mean_force_bw, help="Drop: mean assist force / body weight above."),
    peak_force_bw: float = typer.Option(C.peak_force_bw, help="Drop: peak assist force / body weight above."),
    mean_torque: float = typer.Option(C.mean_torque, help="Drop: mean assist torque (N m) above."),
    mean_joint_err: float = typer.Option(
        C.mean_joint_err, help="Drop: mean joint tracking error (rad) above."
    ),
    mean_body_err: float = typer.Option(C.mean_body_err, help="Drop: mean key-body error (m) above."),
    engine: str = options.ENGINE,
    ray_address: str | None = options.RAY_ADDRESS,
) -> None:
    """Track every trajectory; reruns skip clips already in OUT_DIR/index.jsonl.

    Exit status 0 on success, 1 when any clip failed, 2 when IN_DIR is missing (see ``ikmr_cli.errors``).
    """
    from ikmr_cli.physics.curate import curate_dir
    from ikmr_cli.physics.track_dataset import track_dataset

    cfg = TrackerConfig(max_dt=max_dt, max_force_bw=max_force_bw, max_torque=max_torque)
    with reported():
        summary = track_dataset(in_dir, out_dir, workers=workers, cfg=cfg, engine=Engine(engine, ray_address))
    for path, reason in summary.failed:
        typer.echo(f"failed: {path}: {reason}", err=True)
    sim_s = sum(r["frames"] / r["fps"] for r in summary.records)
    rtf = f", {sim_s / summary.seconds:.1f}x real time" if summary.seconds > 0 and summary.records else ""
    typer.echo(
        f"track: {len(summary.records)} clips, {summary.frames} frames in {summary.seconds:.1f} s{rtf}, "
        f"{summary.skipped} skipped, {len(summary.failed)} failed"
    )
    if curate:
        thresholds = CurationThresholds(
            mean_force_bw=mean_force_bw, peak_force_bw=peak_force_bw, mean_torque=mean_torque,
            mean_joint_err=mean_joint_err, mean_body_err=mean_body_err,
        )  # fmt: skip
        with reported():
            result = curate_dir(out_dir, thresholds)
        for record, why in result.dropped:
            typer.echo(f"dropped {record['id']}: {'; '.join(why)}")
        typer.echo(f"{result.summary()} -> {out_dir / 'curated.jsonl'}")
    if summary.failed:
        raise typer.Exit(EXIT_FAILED)
