"""Joint positions through the commands: ``ikmr inspect`` and ``ikmr convert`` (network and IK) on a folder
of a real clip's positions beside broken files, each of which is named in one line while the rest converts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.io.native import read_native
from ikmr_cli.io.position_layouts import positions_array
from ikmr_cli.io.readers import read_motion

runner = CliRunner()
BROKEN = {"results.npy": "never unpickles", "flat.npy": "(frames, joints, 3)", "nineteen.npy": "19 joints",
          "nan.npy": "NaN", "zero.npy": "zero length"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, motions_dir):
    root = tmp_path_factory.mktemp("positions")
    clip = read_motion(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz", fps=20.0)
    good = positions_array(clip, "smpl22")[:40]
    np.save(root / "walk_smpl22.npy", good)
    (root / "sub").mkdir()
    np.savez(root / "sub" / "walk_h36m.npz", joints=positions_array(clip, "h36m17")[:40] * 1000.0, fps=20.0,
             up_axis="y", unit_scale=0.001)
    np.save(root / "results.npy", np.array({"motion": np.zeros((1, 22, 3, 40))}, dtype=object), allow_pickle=True)
    np.save(root / "flat.npy", good.reshape(40, -1))
    np.save(root / "nineteen.npy", good[:, :19])
    nan = good.copy()
    nan[7] = np.nan
    np.save(root / "nan.npy", nan)
    zero = good.copy()
    zero[:, 4] = zero[:, 1]
    np.save(root / "zero.npy", zero)
    return root


def test_inspect_shows_layout_assumptions_and_spread(dataset):
    result = runner.invoke(app, ["inspect", str(dataset), "--json"])
    assert result.exit_code == 1  # the broken files
    reports = {r["path"].split("/")[-1]: r for r in json.loads(result.stdout)}
    assert reports["walk_smpl22.npy"]["layout"] == "smpl22" and reports["walk_smpl22.npy"]["assumed"]
    assert reports["walk_h36m.npz"]["layout"] == "h36m17" and reports["walk_h36m.npz"]["assumed"] == []
    assert reports["walk_h36m.npz"]["fps"] == 20.0 and reports["walk_h36m.npz"]["bone_spread_cm"] < 0.01
    for name, reason in BROKEN.items():
        assert reason in reports[name]["error"] and "\n" not in reports[name]["error"]
    text = runner.invoke(app, ["inspect", str(dataset / "walk_smpl22.npy"), "--up-axis", "y", "--input-fps", "20"])
    assert text.exit_code == 0 and "layout smpl22" in text.stdout and "bone lengths vary" in text.stdout
    assert "rate and axes from the file or options" in text.stdout


@pytest.mark.parametrize("method", ["ikmr", "ik"])
def test_convert_positions_with_both_methods(dataset, tmp_path, method):
    result = runner.invoke(app, ["convert", str(dataset), str(tmp_path), "--method", method, "--no-progress",
                                 "--workers", "1"])
    assert result.exit_code == 1  # the broken files failed, named one by one
    for name, reason in BROKEN.items():
        assert any(name in line and reason in line for line in result.output.splitlines()), name
    for rel in ("walk_smpl22.npz", "sub/walk_h36m.npz"):
        robot, _ = read_native(tmp_path / rel)
        assert robot.fps == 30.0 and robot.num_frames >= 55 and np.isfinite(robot.dof_pos).all()


def test_direct_refuses_positions(dataset, tmp_path):
    result = runner.invoke(app, ["convert", str(dataset / "walk_smpl22.npy"), str(tmp_path), "--method", "direct",
                                 "--no-progress"])
    assert result.exit_code == 1 and "--method direct" in result.output and "ikmr or ik" in result.output


def test_pairs_label_positions(dataset, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "walk.npy").symlink_to(dataset / "walk_smpl22.npy")
    (src / "nineteen.npy").symlink_to(dataset / "nineteen.npy")
    result = runner.invoke(app, ["pairs", str(src), str(tmp_path / "pairs")])
    assert result.exit_code == 1 and "19 joints" in result.output
    pair = np.load(tmp_path / "pairs" / "walk.npz", allow_pickle=False)
    assert pair["human_quats"].shape[1:] == (22, 4) and np.isfinite(pair["robot_dof_pos"]).all()
    assert float(pair["fps"]) == 30.0
