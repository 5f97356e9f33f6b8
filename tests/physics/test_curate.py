"""Curation: thresholds drop clips with named reasons; the index is read robustly; curated.jsonl is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ikmr_cli.physics.curate import CurationThresholds, curate, curate_dir, read_index, reasons

GOOD = {
    "mean_force_bw": 0.02,
    "peak_force_bw": 0.1,
    "mean_torque": 2.0,
    "mean_joint_err": 0.02,
    "mean_body_err": 0.01,
}


def record(cid: str, **over: float) -> dict:
    return {"id": cid, "file": f"{cid}.npz", "frames": 10, "fps": 30.0, **GOOD, **over}


def test_reasons_name_every_exceeded_threshold() -> None:
    why = reasons(record("a", mean_force_bw=0.9, mean_body_err=0.3), CurationThresholds())
    assert [w.split(" ")[0] for w in why] == ["mean_force_bw", "mean_body_err"]
    assert "0.9 > 0.25" in why[0]
    assert reasons(record("b"), CurationThresholds()) == []
    assert reasons(record("c", peak_force_bw=float("nan")), CurationThresholds())


def test_curate_splits_and_counts_reasons() -> None:
    records = [
        record("ok"),
        record("float", mean_force_bw=1.0, peak_force_bw=1.2),
        record("slip", mean_joint_err=0.5),
    ]
    result = curate(records)
    assert [r["id"] for r in result.kept] == ["ok"]
    assert result.reason_counts() == {"mean_force_bw": 1, "peak_force_bw": 1, "mean_joint_err": 1}
    assert result.summary().startswith("curated: 1 kept, 2 dropped")
    assert [r["id"] for r in curate(records, CurationThresholds(mean_force_bw=2, peak_force_bw=2)).kept] == [
        "ok",
        "float",
    ]


def test_record_without_a_stat_is_an_error() -> None:
    with pytest.raises(ValueError, match="no peak_force_bw"):
        reasons({"id": "x", "mean_force_bw": 0.0}, CurationThresholds())


def test_read_index_skips_torn_lines_and_missing_outputs(tmp_path: Path) -> None:
    for cid in ("a", "b"):
        (tmp_path / f"{cid}.npz").write_bytes(b"")
    lines = [
        json.dumps(record("a", mean_torque=9.0)),
        json.dumps(record("gone")),
        json.dumps(record("a")),
        '{"id": "b", "fi',
    ]
    (tmp_path / "index.jsonl").write_text("\n".join(lines) + "\n")
    recs = read_index(tmp_path)
    assert [r["id"] for r in recs] == ["a"] and recs[0]["mean_torque"] == 2.0  # the later line wins


def test_read_index_refuses_foreign_lines_and_missing_index(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="index.jsonl"):
        read_index(tmp_path)
    (tmp_path / "index.jsonl").write_text('{"x": 1}\n')
    with pytest.raises(ValueError, match=r"index.jsonl:1: not a tracking or filter record"):
        read_index(tmp_path)


def test_curate_dir_writes_the_kept_records(tmp_path: Path) -> None:
    recs = [record("ok"), record("bad", mean_force_bw=0.8)]
    for r in recs:
        (tmp_path / r["file"]).write_bytes(b"")
    (tmp_path / "index.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    result = curate_dir(tmp_path)
    assert len(result.dropped) == 1
    assert [json.loads(x)["id"] for x in (tmp_path / "curated.jsonl").read_text().splitlines()] == ["ok"]
    assert not list(tmp_path.glob(".*.tmp"))


def test_filter_records_are_curated_by_residual_and_deviation(tmp_path: Path) -> None:
    from ikmr_cli.physics.curate import FilterCuration
    from ikmr_cli.physics.filter_dataset import INDEX as FILTER_INDEX

    lines = [{"id": "ok", "file": "ok.npz", "residual_bw_mean": 0.001, "deviation_cm_mean": 2.0},
             {"id": "far", "file": "far.npz", "residual_bw_mean": 0.001, "deviation_cm_mean": 12.0},
             {"id": "unsupported", "file": "unsupported.npz", "residual_bw_mean": 0.05, "deviation_cm_mean": 1.0}]
    for rec in lines:
        (tmp_path / rec["file"]).write_bytes(b"")
    (tmp_path / FILTER_INDEX).write_text("".join(json.dumps(r) + "\n" for r in lines))
    result = curate_dir(tmp_path, FilterCuration(), index=FILTER_INDEX)
    assert [r["id"] for r in result.kept] == ["ok"]
    assert {r["id"]: why[0].split(" ")[0] for r, why in result.dropped} == {
        "far": "deviation_cm_mean", "unsupported": "residual_bw_mean"}
