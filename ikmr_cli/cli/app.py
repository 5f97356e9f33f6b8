"""The typer application that every ``*_cmd`` module adds its command to.

Help reads as written: a command's docstring and every option's help are reflowed here, once for all
commands, into paragraphs the terminal wraps at its own width (the source's line breaks are only
source formatting); the first sentence stands alone as the summary that ``ikmr --help`` lists. The
text is shown literally (no Rich markup), and a default that is a file of the checkout shows as its
path there (``models/ikmr_g1``), not as this installation's absolute path.
"""

from __future__ import annotations

import inspect
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from typer.core import TyperCommand, TyperGroup

from ikmr_cli import __version__, paths
from ikmr_cli.errors import EXIT_INTERRUPTED, IkmrError
from ikmr_cli.human.skeleton import word_notice

_SENTENCE_END = re.compile(r"(?<=[.!?])\s+(?=[A-Z`(\"'])")


def reflow(text: str | None) -> list[str]:
    """Help text as paragraphs of one line each (the docstring's blank lines separate them)."""
    return [" ".join(p.split()) for p in inspect.cleandoc(text or "").split("\n\n") if p.strip()]


def summary(paragraphs: list[str]) -> str:
    """The first sentence of the first paragraph: the line a command list shows."""
    return _SENTENCE_END.split(paragraphs[0], maxsplit=1)[0] if paragraphs else ""


def shipped_default(value: Any) -> str | None:
    """A default inside the checkout (``paths.ROOT``) as a path from it; a checkpoint without its suffix."""
    if not isinstance(value, Path):
        return None
    try:  # not resolved: the shipped name, not the file a link in models/ points at
        rel = Path(os.path.abspath(value)).relative_to(os.path.abspath(paths.ROOT))
    except ValueError:
        return None
    return (rel.with_suffix("") if rel.suffix == ".safetensors" else rel).as_posix()


def _tidy_params(params: list[Any]) -> None:
    for param in params:
        if getattr(param, "help", None):
            param.help = escape("\n\n".join(reflow(param.help)))
        if (shown := shipped_default(param.default)) is not None:
            # The rendered default only: the value the command receives stays the absolute path.
            param._extract_default_help_str = lambda *, ctx, shown=shown: shown  # type: ignore[union-attr]


def _tidy(command: TyperCommand | TyperGroup) -> None:
    """Reflow a command's help and its parameters' (see the module docstring)."""
    paragraphs = reflow(command.help)
    if paragraphs:
        head = summary(paragraphs)
        rest = paragraphs[0][len(head):].strip()
        command.help = escape("\n\n".join([head, *filter(None, [rest]), *paragraphs[1:]]))
        command.short_help = command.short_help or escape(head)
    _tidy_params(command.params)


class HelpCommand(TyperCommand):
    """A typer command whose help reads as written."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _tidy(self)


class HelpGroup(TyperGroup):
    """The ``ikmr`` group, its help tidied like its commands'."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _tidy(self)


class _App(typer.Typer):
    """``typer.Typer`` whose commands are ``HelpCommand`` unless a command names another class."""

    def command(self, *args: Any, cls: type[TyperCommand] | None = None, **kwargs: Any) -> Any:
        return super().command(*args, cls=cls or HelpCommand, **kwargs)


app = _App(
    cls=HelpGroup,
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
