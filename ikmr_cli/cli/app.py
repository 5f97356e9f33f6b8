"""The typer application that every ``*_cmd`` module adds its command to."""

from __future__ import annotations

import typer

from ikmr_cli import __version__

app = typer.Typer(
    name="ikmr",
    help="IKMR: convert human motion-capture datasets into Unitree G1 (29-DoF) joint trajectories.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ikmr {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """IKMR: human motion datasets to Unitree G1 trajectories."""
