"""The typer application that every ``*_cmd`` module adds its command to."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import typer

from ikmr_cli import __version__
from ikmr_cli.errors import EXIT_INTERRUPTED, IkmrError
from ikmr_cli.human.skeleton import word_notice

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
    word_notice("notice: no --body-model given: {}".format)


@contextmanager
def reported(interrupted: str = "interrupted") -> Iterator[None]:
    """A command's work: a package error ends it with one line on stderr and its exit code (the table
    in ``ikmr_cli.errors``), Ctrl-C with ``interrupted`` and 130. Anything else is a bug: its traceback
    shows."""
    try:
        yield
    except IkmrError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(err.exit_code) from err
    except KeyboardInterrupt:
        typer.echo(f"\n{interrupted}", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
