"""``ikmr synth``: writes the dataset tree and a summary; bad options get a one-line error."""

from __future__ import annotations

from typer.testing import CliRunner

from ikmr_cli.cli import app

runner = CliRunner()


def test_synth_writes_clips_and_summary(tmp_path):
    result = runner.invoke(app, ["synth", str(tmp_path), "--clips", "3", "--minutes", "0.15", "--seed", "4",
                                 "--kinds", "walk,squat", "--no-progress"])
    assert result.exit_code == 0, result.output
    files = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*_poses.npz"))
    assert files == ["IKMRSynth/S01/squat_0001_poses.npz", "IKMRSynth/S01/walk_0000_poses.npz",
                     "IKMRSynth/S01/walk_0002_poses.npz"]
    assert "wrote 3 clips" in result.output and "squat 1, walk 2" in result.output
    assert "s of motion" in result.output


def test_synth_rejects_unknown_kind(tmp_path):
    result = runner.invoke(app, ["synth", str(tmp_path), "--kinds", "walk,moonwalk", "--no-progress"])
    assert result.exit_code == 2
    assert "unknown motion kind" in result.output and "moonwalk" in result.output
    assert not list(tmp_path.rglob("*.npz"))
