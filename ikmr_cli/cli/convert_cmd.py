"""``ikmr convert``: a whole motion dataset to G1 trajectories, streamed, resumable, in several formats."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli import paths
from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.cluster import Engine
from ikmr_cli.errors import EXIT_FAILED
from ikmr_cli.io.exports import BEYONDMIMIC_FPS
from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
from ikmr_cli.pipeline.outputs import FORMATS, parse_formats


@app.command()
def convert(
    src: Path = typer.Argument(..., help="A motion file or a dataset folder (AMASS layout, BVH, ASF/AMC, joint positions .npy/.npz)."),
    out_dir: Path = typer.Argument(..., help="Output folder; its tree mirrors the source tree."),
    method: str = typer.Option("ikmr", "--method", help="ikmr (the network), ik (mink IK baseline) or direct."),
    fmt: list[str] = typer.Option(["npz"], "--format", metavar="FORMAT[,...]", help=f"Output formats, repeated or comma-separated: "
                                  f"{', '.join(FORMATS)}."),
    checkpoint: Path = typer.Option(paths.DEFAULT_CHECKPOINT, "--checkpoint", help="Model checkpoint (ikmr)."),
    batch: int = typer.Option(1024, "--batch", help="Windows per model call."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda."),
    dtype: str = typer.Option("float32", "--dtype", help="float32 or bfloat16."),
    fps: float = typer.Option(BEYONDMIMIC_FPS, "--fps", help="Rate of the BeyondMimic and holosoma exports."),
    check: bool = typer.Option(False, "--check", help="Run the MuJoCo feasibility checks per file."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Redo files that are already done."),
    workers: int = typer.Option(2, "--workers",
                                help="Worker processes (ikmr: read and write clips; ik, direct: retarget)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar over frames."),
    fallback: str = typer.Option(
        "ik", "--fallback",
        help="ikmr: a clip the guard rejects (inputs far outside the training data, or key bodies far from the "
             "scaled human keypoints) is redone by the IK teacher (ik) or written as the network made it (none); "
             "either way it is named, and its manifest record carries the guard's measures."),
    refine: bool = typer.Option(
        True, "--refine/--no-refine",
        help="ikmr: a few batched Gauss-Newton steps on the network's output: key bodies toward the scaled human "
             "keypoints, planted soles flat on the floor, arm/body and leg/leg capsules apart (docs/model.md)."),
    dynamics_filter: bool = typer.Option(
        False, "--filter/--no-filter",
        help="Every clip through the dynamics filter before writing: floor forces inside friction pyramids, "
             "torque limits, no support from nowhere (docs/validate.md; ~300 frames/s per worker). A clip it "
             "cannot follow is written unfiltered and named."),
    body_model: Path | None = options.BODY_MODEL,
    joint_map: Path | None = options.JOINT_MAP,
    asf: Path | None = options.ASF,
    input_fps: float | None = options.INPUT_FPS,
    up_axis: str | None = options.UP_AXIS,
    layout: str | None = options.LAYOUT,
    engine: str = options.ENGINE,
    ray_address: str | None = options.RAY_ADDRESS,
) -> None:
    """Convert motion files to G1 trajectories; exit 0 only if every file converted."""
    with reported(f"interrupted: the files finished so far are in {out_dir} (manifest.jsonl); "
                  "run the same command again to convert the rest"):
        opts = ConvertOptions(read=options.read_options(body_model, joint_map, asf,
                                                   options.position_options(input_fps, up_axis, layout)), method=method,
                              formats=parse_formats(options.comma_list(fmt)), checkpoint=checkpoint, batch=batch,
                              device=device, dtype=dtype, fps=fps, check=check, overwrite=overwrite,
                              workers=workers, progress=progress, fallback=fallback, refine=refine,
                              filter=dynamics_filter,
                              engine=Engine(engine, ray_address))
        summary = convert_dataset(src, out_dir, opts, echo=typer.echo)
    for rec in summary.records:
        if rec.status != "ok":
            typer.echo(f"{'skipped' if rec.status == 'skipped' else 'failed'}: {rec.error}", err=True)
            continue
        if rec.filter and "lost" in rec.filter:
            typer.echo(f"filter: {rec.filter['lost']}; written unfiltered", err=True)
        if rec.guard and rec.guard.get("reason"):
            done = "redone by IK" if rec.fallback == "ik" else "written as the network made it (--fallback none)"
            typer.echo(f"guard: {rec.source}: {rec.guard['reason']}; {done}", err=True)
    if summary.failed:
        raise typer.Exit(EXIT_FAILED)
