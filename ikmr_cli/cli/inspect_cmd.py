"""``ikmr inspect``: what is in motion files (format, frames, fps, duration, body height, root travel; for
joint positions the layout, the assumed rate and axes and the bone-length spread)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported
from ikmr_cli.errors import EXIT_FAILED
from ikmr_cli.human.motion import NUM_JOINTS
from ikmr_cli.io.readers import FileReport, inspect_paths


def _line(report: FileReport) -> str:
    joints = len(report.joints_present or ())
    line = (f"{report.path}: {report.format}, {report.frames} frames at {report.fps:g} fps "
            f"({report.duration_s:.2f} s), body height {report.body_height_m:.2f} m (head to foot joints), "
            f"root travel {report.root_travel_m:.2f} m, joints {joints}/{NUM_JOINTS}")
    if report.layout is None:
        return line
    assumed = f"assumed {', '.join(report.assumed)}" if report.assumed else "rate and axes from the file or options"
    derived = f"; derived {', '.join(report.derived)}" if report.derived else ""
    smoothed = (f"filtered over {report.smoothed_s:.2f} s" if report.smoothed_s else "left unfiltered")
    return (f"{line}; joint positions, layout {report.layout}, {assumed}; bone lengths vary by up to "
            f"{report.bone_spread_cm:.1f} cm std ({report.worst_bone}), one skeleton of median lengths used; "
            f"jitter {report.jitter_cm:.1f} cm, {smoothed}{derived}")


@app.command()
def inspect(
    files: list[Path] = typer.Argument(..., help="Motion files or directories (searched recursively)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per file."),
    body_model: Path | None = options.BODY_MODEL,
    joint_map: Path | None = options.JOINT_MAP,
    asf: Path | None = options.ASF,
    input_fps: float | None = options.INPUT_FPS,
    up_axis: str | None = options.UP_AXIS,
    layout: str | None = options.LAYOUT,
) -> None:
    """Show what is in motion files: format, frames, fps, duration, body height, root travel; for joint
    positions also the layout, the assumed rate and axes and the bone-length spread."""
    with reported():
        reports = inspect_paths(files, body_model=body_model, joint_map=joint_map, asf=asf,
                                positions=options.position_options(input_fps, up_axis, layout))
    if as_json:
        typer.echo(json.dumps([dataclasses.asdict(r) for r in reports], indent=1))
    else:
        for r in reports:
            if r.error is not None:
                typer.echo(f"error: {r.error}", err=True)
            elif r.notice is not None:
                typer.echo(f"notice: {r.notice}", err=True)
            else:
                typer.echo(_line(r))
    if any(r.error is not None for r in reports):
        raise typer.Exit(EXIT_FAILED)
