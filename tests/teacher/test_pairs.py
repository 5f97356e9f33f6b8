"""Training pairs: the architecture's layout, synth detection, resumable, bad files named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ikmr_cli.teacher.ik import ik_settings
from ikmr_cli.teacher.pairs import build_pairs, clip_id, is_synth


def _short_copy(src: Path, dst: Path, frames: int = 48, **extra) -> None:
    """The first ``frames`` of an AMASS clip (120 fps: 12 frames at 30 fps)."""
    with np.load(src, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    for key in ("poses", "trans", "dmpls"):
        if key in arrays:
            arrays[key] = arrays[key][:frames]
    dst.parent.mkdir(parents=True, exist_ok=True)
    np.savez(dst, **arrays, **extra)


@pytest.fixture()
def dataset(tmp_path, motions_dir) -> Path:
    src = motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz"
    root = tmp_path / "data"
    _short_copy(src, root / "real" / "walk_poses.npz")
    _short_copy(src, root / "synth" / "s1_poses.npz")
    _short_copy(src, root / "other" / "tagged_poses.npz", ikmr_synth=np.bool_(True))
    (root / "bad_poses.npz").write_bytes(b"not a zip file")
    return root


def test_pairs_layout_kinds_failures_and_resume(dataset, tmp_path):
    out = tmp_path / "pairs"
    summary = build_pairs(dataset, out, workers=1, fps=30.0)
    assert summary.clips == 3 and summary.frames == 3 * 12
    assert [p.name for p, _ in summary.failed] == ["bad_poses.npz"]
    assert "bad_poses.npz" in summary.failed[0][1]
    index = [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines()]
    kinds = {rec["id"]: rec["kind"] for rec in index}
    assert kinds == {"real__walk_poses": "real", "synth__s1_poses": "synth", "other__tagged_poses": "synth"}
    rec = index[0]
    assert set(rec) == {"id", "source", "frames", "fps", "seconds", "kind", "teacher"}
    assert rec["teacher"] == ik_settings()
    assert rec["frames"] == 12 and rec["seconds"] == pytest.approx(0.4)
    with np.load(out / f"{rec['id']}.npz", allow_pickle=False) as d:
        assert float(d["fps"]) == 30.0 and str(d["source"]) == rec["source"]
        assert d["human_quats"].shape == (12, 22, 4) and d["human_root_pos"].shape == (12, 3)
        assert d["human_offsets"].shape == (22, 3) and d["robot_dof_pos"].shape == (12, 29)
        assert d["robot_root_pos"].shape == (12, 3) and d["robot_root_quat"].shape == (12, 4)
    assert not list(out.glob(".*tmp"))  # no temp files left behind
    again = build_pairs(dataset, out, workers=1, fps=30.0)
    assert again.clips == 0 and again.skipped == 3 and len(again.failed) == 1 and again.other_teacher == 0
    # a clip labelled by other teacher settings is kept, and counted
    lines = (out / "index.jsonl").read_text().splitlines()
    lines[0] = json.dumps({**json.loads(lines[0]), "teacher": "another"})
    (out / "index.jsonl").write_text("\n".join(lines) + "\n")
    kept = build_pairs(dataset, out, workers=1, fps=30.0)
    assert kept.clips == 0 and kept.skipped == 3 and kept.other_teacher == 1


def test_limit_and_ids(dataset, tmp_path):
    summary = build_pairs(dataset, tmp_path / "p", fps=30.0, limit=1)
    assert summary.clips + len(summary.failed) == 1
    assert clip_id(dataset / "real" / "walk_poses.npz", dataset) == "real__walk_poses"
    assert is_synth(dataset / "synth" / "s1_poses.npz") and not is_synth(dataset / "real" / "walk_poses.npz")


def test_missing_source_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        build_pairs(tmp_path / "absent", tmp_path / "out", fps=30.0)


def test_links_that_lead_nowhere_are_named_not_labelled(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "gone_poses.npz").symlink_to(tmp_path / "nowhere.npz")
    summary = build_pairs(tmp_path / "src", tmp_path / "out", fps=30.0)
    assert summary.clips == 0 and not summary.failed
    assert [(p.name, why.split(" (")[0]) for p, why in summary.broken] == [("gone_poses.npz", "dangling link")]
