"""``--engine ray`` refused in one line: without the ray extra, at an address nothing listens on, and
with option combinations that cannot work (no Ray is started here)."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.cluster import Engine
from ikmr_cli.errors import UsageError


@pytest.fixture()
def src(tmp_path: Path, motions_dir: Path) -> Path:
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "run_poses.npz").symlink_to(motions_dir / "amass_like" / "amp_humanoid_run_poses.npz")
    return tmp_path / "src"


def _one_error_line(output: str) -> str:
    assert "Traceback" not in output and output.count("error:") == 1, output
    return next(line for line in output.splitlines() if line.startswith("error:"))


@pytest.mark.parametrize("command", [["convert", "--method", "direct"], ["pairs"], ["track"]])
def test_without_the_extra_one_line_says_what_to_install(src: Path, tmp_path: Path, command: list[str],
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # ``import ray`` raises ImportError, as without the extra
    res = CliRunner().invoke(app, [command[0], str(src), str(tmp_path / "out"), *command[1:], "--engine", "ray"])
    assert res.exit_code == 2
    assert 'pip install "ikmr[ray]"' in _one_error_line(res.output)
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").rglob("*.npz"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("command", [["convert", "--method", "direct"], ["pairs"]])
def test_an_unreachable_address_is_one_line(src: Path, tmp_path: Path, command: list[str]) -> None:
    address = f"127.0.0.1:{_free_port()}"
    res = CliRunner().invoke(app, [command[0], str(src), str(tmp_path / "out"), *command[1:], "--engine", "ray",
                                   "--ray-address", address])
    assert res.exit_code == 2
    assert f"cannot reach the Ray cluster at {address}" in _one_error_line(res.output)


def test_engine_options_that_cannot_work_are_refused(src: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["convert", str(src), str(tmp_path / "out"), "--ray-address", "auto"])
    assert res.exit_code == 2 and "--ray-address needs --engine ray" in _one_error_line(res.output)
    res = CliRunner().invoke(app, ["pairs", str(src), str(tmp_path / "out"), "--engine", "spark"])
    assert res.exit_code == 2 and "unknown engine 'spark'" in _one_error_line(res.output)
    with pytest.raises(UsageError):
        Engine("dask")
