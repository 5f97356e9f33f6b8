"""``ikmr validate`` on native files written by io.native: tables, JSON, plots, folders, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.io.native import write_native
from ikmr_cli.physics.validate import validate_paths
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion

PROVENANCE = {"source": "crafted", "ikmr_version": "test", "checkpoint_sha256": ""}


def standing(frames: int = 30) -> RobotMotion:
    q = load_mj_model().key("home").qpos
    return RobotMotion(
        30.0,
        np.tile(q[:3], (frames, 1)),
        np.tile(q[3:7], (frames, 1)),
        np.tile(q[7:], (frames, 1)),
        "crafted",
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("trajectories")
    good = write_native(root / "clips" / "good.npz", standing(), provenance=PROVENANCE)
    broken = standing()
    broken.dof_pos[10:21, DOF_ORDER.index("left_elbow_joint")] = 2.2
    bad = write_native(root / "clips" / "bad.npz", broken, provenance=PROVENANCE)
    np.savez(root / "clips" / "export.npz", joint_pos=np.zeros((3, 29)))  # another format: skipped in folders
    junk = root / "junk.npz"
    junk.write_bytes(b"not an npz")
    return {"root": root, "good": good, "bad": bad, "junk": junk}


def test_passing_file_exits_0_with_a_table(files):
    result = CliRunner().invoke(app, ["validate", str(files["good"])])
    assert result.exit_code == 0, result.output
    assert "PASS" in result.output and "joint_torque" in result.output


def test_failing_file_exits_1_and_names_the_frames(files):
    result = CliRunner().invoke(app, ["validate", str(files["bad"])])
    assert result.exit_code == 1
    assert "left_elbow_joint: worst 0.1056 in 10-20" in result.output


def test_unreadable_input_exits_2_with_a_one_line_reason(files):
    result = CliRunner().invoke(app, ["validate", str(files["good"]), str(files["junk"])])
    assert result.exit_code == 2
    assert f"ERROR {files['junk']}:" in result.output
    missing = CliRunner().invoke(app, ["validate", str(files["root"] / "nope.npz")])
    assert missing.exit_code == 2 and "no such file" in missing.output


def test_folder_json_and_thresholds(files):
    result = CliRunner().invoke(app, ["validate", str(files["root"] / "clips"), "--json"])
    assert result.exit_code == 1
    report = json.loads(result.output)
    assert [f["path"].rsplit("/", 1)[1] for f in report["files"]] == ["bad.npz", "good.npz"]
    assert report["skipped"][0].endswith("export.npz")
    limits = next(c for c in report["files"][0]["checks"] if c["name"] == "joint_limits")
    assert limits["frames"] == [[10, 20]]
    # A looser limit tolerance lets the 0.106 rad excess through.
    loose = CliRunner().invoke(app, ["validate", str(files["bad"]), "--limit-tol", "0.2"])
    assert "joint_limits        pass" in loose.output


def test_summary_and_plot(files, tmp_path):
    validation = validate_paths([files["root"] / "clips"])
    assert validation.exit_code == 1
    assert validation.summary().startswith(
        "2 trajectories: 1 pass, 1 fail, 0 unreadable; 1 non-native NPZ skipped"
    )
    out = tmp_path / "plot.png"
    result = CliRunner().invoke(app, ["validate", str(files["good"]), "--plot", str(out)])
    assert result.exit_code == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
