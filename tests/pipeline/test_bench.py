"""``ikmr bench`` on a tiny generated dataset: every figure present, positive, and consistent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from ikmr_cli.cli.bench_cmd import table
from ikmr_cli.model.checkpoint import save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.pipeline.bench import BenchOptions, run_bench
from ikmr_cli.pipeline.stages import STAGES

KEYS = ("model_fps", "end_to_end_fps", "ik_fps", "ratio_end_to_end", "peak_rss_mb", "batch", "device", "dtype",
        "seam_jerk_ratio", "seam_jerk_ratio_no_blend")


def test_bench_reports_every_figure(tmp_path: Path) -> None:
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "rand.safetensors", IKMR(), window=64, overlap=16)
    opts = BenchOptions(clips=2, batch=32, checkpoint=ckpt, repeats=1, e2e_repeats=2, ik_clips=1, seam_clips=2,
                        stage_clips=2)
    r = run_bench(opts, work_dir=tmp_path)
    assert all(k in r for k in KEYS)
    assert r["batch"] == 32 and r["device"] == "cpu" and r["dtype"] == "float32"
    assert r["end_to_end_files"] == 2 and r["end_to_end_frames"] > 2 * 64
    assert 0 < r["ik_frames"] < r["end_to_end_frames"]  # one of the two clips, whole
    assert r["ratio_end_to_end"] == pytest.approx(r["end_to_end_fps"] / r["ik_fps"])
    assert len(r["end_to_end_fps_runs"]) == 2 and min(r["end_to_end_fps_runs"]) <= r["end_to_end_fps"]
    assert min(r["model_fps"], r["end_to_end_fps"], r["ik_fps"], r["peak_rss_mb"]) > 0
    assert 0 < r["seam_jerk_ratio"] < 10 and 0 < r["seam_jerk_ratio_no_blend"] < 10
    # An untrained network's windows disagree, so a hard cut shows at the seams and the cross-fade hides
    # it (seeds 0-13: 0.975-0.984 blended, 0.994-1.008 hard-cut); a trained one's windows agree so well
    # that on real clips the two differ by noise either way.
    assert r["seam_jerk_ratio"] < r["seam_jerk_ratio_no_blend"]
    assert r["refine"] and r["stages_frames"] == r["end_to_end_frames"]  # both clips, every stage timed
    assert list(r["stages_us_per_frame"]) == list(STAGES) and min(r["stages_us_per_frame"].values()) > 0
    busy = min(os.cpu_count(), opts.workers)  # on a CPU the workers hold the network: no model thread
    assert r["end_to_end_core_us_per_frame"] == pytest.approx(busy * 1e6 / r["end_to_end_fps"])
    assert r["ik_us_per_frame"] == pytest.approx(1e6 / r["ik_fps"])
    assert all(f"{stage} " in table(r) for stage in STAGES)
    assert not list(tmp_path.glob("ikmr-bench-*"))  # the generated dataset is removed
