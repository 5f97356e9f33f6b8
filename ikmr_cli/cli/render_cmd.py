"""``ikmr render``: offscreen MuJoCo video (.mp4, .gif) or key-frame strip (.png) of a trajectory."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.cli import options
from ikmr_cli.cli.app import app, reported


@app.command()
def render(
    traj: Path = typer.Argument(..., help="Native trajectory NPZ."),
    out: Path = typer.Argument(..., help="Output .mp4, .gif or .png (a strip of key frames)."),
    source: Path | None = typer.Option(
        None, "--source", help="Source human motion file to overlay (any format convert reads)."),
    body_model: Path | None = options.BODY_MODEL,
    joint_map: Path | None = options.JOINT_MAP,
    asf: Path | None = options.ASF,
    robot_xml: Path | None = typer.Option(None, "--robot-xml", help="Another G1 MJCF (e.g. with meshes)."),
    fps: float | None = typer.Option(
        None, "--fps", help="Video frame rate (default: the trajectory's, max 50)."
    ),
    width: int = typer.Option(480, "--width", min=16, help="Image width in pixels."),
    height: int = typer.Option(480, "--height", min=16, help="Image height in pixels."),
    frames: int = typer.Option(6, "--frames", min=1, help="Key frames in a .png strip."),
) -> None:
    """Render a trajectory with a tracking camera, no display needed (EGL or OSMesa).

    With --source the human motion is drawn beside the robot. It is read as convert reads it: a rig
    that needs --joint-map, --asf or --body-model to convert needs the same option here.
    """
    from ikmr_cli.io.native import read_native
    from ikmr_cli.physics.render import RenderConfig, render_trajectory

    with reported():
        motion, _ = read_native(traj)
        human = options.read_options(body_model, joint_map, asf).read(source) if source is not None else None
        cfg = RenderConfig(width=width, height=height, fps=fps, strip_frames=frames)
        path = render_trajectory(motion, out, cfg, human=human, xml=robot_xml)
    typer.echo(f"wrote {path}")
