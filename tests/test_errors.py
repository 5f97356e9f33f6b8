"""One error hierarchy: every exception class of the package is an IkmrError with an exit code from
the one table; the commands map them and nothing else."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest
import typer

import ikmr_cli
from ikmr_cli.cli.app import reported
from ikmr_cli.errors import (
    EXIT_FAILED,
    EXIT_USAGE,
    IkmrError,
    InputError,
    InputNotFound,
    OutputError,
    UsageError,
)
from ikmr_cli.model.checkpoint import CheckpointError
from ikmr_cli.train.finetune import NothingCurated


def _exception_classes() -> list[type]:
    found = []
    for info in pkgutil.walk_packages(ikmr_cli.__path__, "ikmr_cli."):
        module = importlib.import_module(info.name)
        found += [c for _, c in inspect.getmembers(module, inspect.isclass)
                  if issubclass(c, BaseException) and c.__module__ == info.name]
    return found


def test_every_exception_of_the_package_is_an_ikmr_error() -> None:
    classes = _exception_classes()
    assert len(classes) >= 10
    assert [c.__qualname__ for c in classes if not issubclass(c, IkmrError)] == []
    assert all(c.exit_code in (EXIT_FAILED, EXIT_USAGE) for c in classes)


def test_one_table_of_exit_codes() -> None:
    assert UsageError.exit_code == InputError.exit_code == InputNotFound.exit_code == CheckpointError.exit_code == 2
    assert OutputError.exit_code == NothingCurated.exit_code == 1
    assert issubclass(InputNotFound, FileNotFoundError) and issubclass(OutputError, OSError)


@pytest.mark.parametrize(("raised", "code"), [(CheckpointError("x: checkpoint not found"), 2),
                                              (OutputError("x: cannot write"), 1), (KeyboardInterrupt(), 130)])
def test_a_command_maps_package_errors_and_ctrl_c(raised: BaseException, code: int,
                                                  capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(typer.Exit) as out, reported():
        raise raised
    assert out.value.exit_code == code
    assert capsys.readouterr().err.strip().splitlines()[-1] in (f"error: {raised}", "interrupted")


def test_anything_else_is_a_bug_and_keeps_its_traceback() -> None:
    with pytest.raises(ZeroDivisionError), reported():
        _ = 1 / 0
