"""``ikmr eval CHECKPOINT... --data DIR --out DIR``: the IK baseline and checkpoints side by side on held-out clips."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.evaluate.suite import DEFAULT_NOISES, default_cache


def _floats(texts: list[str]) -> tuple[float, ...]:
    try:
        values = tuple(map(float, texts))
    except ValueError as exc:
        raise typer.BadParameter(f"{','.join(texts)!r} is not a comma-separated list of numbers") from exc
    if not values or any(v < 0 for v in values):
        raise typer.BadParameter(f"{','.join(texts)!r}: give one or more noise stds >= 0 (m)")
    return values


@app.command("eval")
def eval_cmd(
    checkpoints: list[Path] = typer.Argument(..., help="Checkpoints (.safetensors with their .json cards)."),
    data: Path = typer.Option(..., "--data", help="Folder (or file) of held-out motion clips."),
    out: Path = typer.Option(Path("docs/evaluation"), "--out", help="Where evaluation.md, .json and PNGs go."),
    noise: list[str] = typer.Option([",".join(f"{n:g}" for n in DEFAULT_NOISES)], "--noise", metavar="STD[,...]",
                                    help="Root-translation noise stds (m), repeated or comma-separated."),
    clips: list[str] = typer.Option([], "--clips", metavar="FILE|ID[,...]", help="Only these clip ids: files (one a line) or id,id,..."),
    seed: int = typer.Option(0, "--seed", help="Seed of the noise."),
    cache: Path = typer.Option(None, "--cache", help="Cache of noisy outputs [default: ~/.cache/ikmr/eval]."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Recompute every noisy output."),
    unrefined: bool = typer.Option(False, "--unrefined",
                                   help="Also evaluate each checkpoint without the refinement (convert --no-refine)."),
) -> None:
    """Measure the IK baseline and checkpoints side by side on held-out clips.

    Throughput, smoothness, robustness to root noise, seams, key-body error, vertical motion and flight,
    limits, checks and plausibility, tracker assistance and latent correlation: every number measured by
    this run."""
    from ikmr_cli.evaluate.quality import RANGE_BAND
    from ikmr_cli.evaluate.report import write_report
    from ikmr_cli.evaluate.suite import EvalConfig, evaluate

    noises = options.comma_list(noise)
    with reported():
        cfg = EvalConfig(noises=_floats(noises), seed=seed, ids=options.clip_ids(clips),
                         cache=None if no_cache else (cache or default_cache()), unrefined=unrefined)
        # The command as it reruns (every option spelt out, the cache left out: it changes no number).
        words = ["eval", *map(str, checkpoints), "--data", str(data), "--out", str(out), "--noise", ",".join(noises),
                 *(w for c in clips for w in ("--clips", c)), "--seed", str(seed),
                 *(["--unrefined"] if unrefined else [])]
        ev = evaluate(checkpoints, data, cfg, command="ikmr " + shlex.join(words))
        md = write_report(ev, out)
    lo, hi = RANGE_BAND
    for q in ev.quality:
        assist = "diverged" if q.assist_mean_force_bw is None else f"{q.assist_mean_force_bw:.3f} BW"
        within = q.vertical["range_ratio_within"]
        typer.echo(f"{q.method}: {q.frames_per_s:,.0f} frames/s, jerk {q.mean_jerk_rad_s3:.1f} rad/s^3, "
                   f"assist {assist}, checks passed {100 * q.checks_passed:.0f} %, "
                   f"pelvis range within {lo:g}-{hi:g}x the source's on {'—' if within is None else f'{100 * within:.0f} %'}"
                   f" of the clips, {q.vertical['flight_frames']} flight frames")
    typer.echo(f"wrote {md}")
