"""``ikmr filter``: a file or a folder through the dynamics filter; lost clips named, exit codes."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.robot.g1 import load_mj_model
from ikmr_cli.robot.motion import RobotMotion

PROVENANCE = {"source": "crafted", "ikmr_version": "test", "checkpoint_sha256": ""}


def hovering(frames: int = 45) -> RobotMotion:
    """The home pose 3 cm above the floor: the filter must land it."""
    q = load_mj_model().key("home").qpos
    root = np.tile(q[:3], (frames, 1))
    root[:, 2] += 0.03
    return RobotMotion(30.0, root, np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)), "crafted")


def test_filter_one_file_to_a_file(tmp_path):
    src = write_native(tmp_path / "hover.npz", hovering(), provenance=PROVENANCE)
    out = tmp_path / "out" / "landed.npz"
    result = CliRunner().invoke(app, ["filter", str(src), str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert "residual" in result.output and "1 clips" in result.output
    motion, _ = read_native(out)
    assert motion.root_pos[-1, 2] < hovering().root_pos[0, 2] - 0.025  # it came down


def test_a_lost_clip_is_named_and_exits_1(tmp_path):
    lost = hovering()
    lost.root_pos[10:, 1] += 2.0
    src = write_native(tmp_path / "in" / "lost.npz", lost, provenance=PROVENANCE)
    result = CliRunner().invoke(app, ["filter", str(src.parent), str(tmp_path / "out"), "--no-progress"])
    assert result.exit_code == 1
    assert "lost.npz" in result.output and "lost the reference at frame 10" in result.output
    assert not (tmp_path / "out" / "lost.npz").exists()


def test_a_missing_input_exits_2(tmp_path):
    result = CliRunner().invoke(app, ["filter", str(tmp_path / "nope"), str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "nope" in result.output
