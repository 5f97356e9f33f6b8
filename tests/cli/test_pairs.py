"""``ikmr pairs`` wires build_pairs: summary line, failures named, exit codes."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

from ikmr_cli.cli import app


def test_pairs_command(tmp_path, motions_dir):
    src = tmp_path / "data"
    src.mkdir()
    with np.load(motions_dir / "amass_like" / "cmu_02_04_poses.npz", allow_pickle=False) as d:
        arrays = {k: (d[k][:40] if k in ("poses", "trans", "dmpls") else d[k]) for k in d.files}
    np.savez(src / "a_poses.npz", **arrays)
    runner = CliRunner()
    res = runner.invoke(app, ["pairs", str(src), str(tmp_path / "out"), "--fps", "30"])
    assert res.exit_code == 0, res.output
    assert "pairs: 1 clips, 10 frames" in res.output and "frames/s" in res.output
    (src / "b_poses.npz").write_bytes(b"garbage")
    res = runner.invoke(app, ["pairs", str(src), str(tmp_path / "out")])
    assert res.exit_code == 1
    assert "b_poses.npz" in res.output and "1 skipped, 1 failed" in res.output
    res = runner.invoke(app, ["pairs", str(tmp_path / "nope"), str(tmp_path / "out")])
    assert res.exit_code == 2 and "no such file" in res.output
