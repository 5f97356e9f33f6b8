"""The converter's worker processes: per-clip work, and a pool that survives a dead worker."""

from __future__ import annotations

import os
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.parallel import ClipFailure
from ikmr_cli.pipeline import work
from ikmr_cli.pipeline.infer import ClipInput
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine import RefineConfig
from ikmr_cli.teacher.scaling import KEY_LINKS


def _die() -> None:
    os._exit(3)  # a crash in native code, as the pool sees it


def _settings(tmp_path: Path, fallback: str = "none") -> work.ClipSettings:
    return work.ClipSettings(tmp_path, checkpoint="sha", options="opt", norm=ft.FeatureNorm.identity(),
                             fallback=fallback)


def test_a_dead_worker_fails_its_clip_and_the_pool_goes_on(tmp_path: Path, motions_dir: Path) -> None:
    with work.WorkerPool(1, _settings(tmp_path), G1Kinematics()) as pool:
        with pytest.raises(BrokenProcessPool):
            pool.submit(_die).result()
        clip = pool.submit(work.prepare, motions_dir / "amass_like" / "cmu_09_06_poses.npz").result()
    assert isinstance(clip, ClipInput) and clip.xa.shape == (clip.num_frames, ft.HUMAN_DIM)
    assert clip.xa.dtype == np.float32 and clip.root.heading.shape == (clip.num_frames,)
    assert clip.targets.shape == (clip.num_frames, len(KEY_LINKS), 3)


def test_prepare_reports_instead_of_raising(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(work, "_settings", _settings(tmp_path))  # this process stands in for a worker
    broken = tmp_path / "broken_poses.npz"
    broken.write_bytes(b"not a zip")
    shape = tmp_path / "shape.npz"
    shape.write_bytes(b"")
    bad, skipped = work.prepare(broken), work.prepare(shape)
    assert isinstance(bad, ClipFailure) and str(broken) in bad.message and not bad.skipped
    assert isinstance(skipped, ClipFailure) and skipped.skipped and skipped.message.startswith("NotAMotion:")


@pytest.mark.parametrize("refine", [None, RefineConfig()], ids=["unrefined", "refined"])
def test_clips_finished_together_are_written_as_if_alone(tmp_path: Path, motions_dir: Path,
                                                        monkeypatch: pytest.MonkeyPatch,
                                                        refine: RefineConfig | None) -> None:
    """One call finishes several clips: a clip that cannot be decoded or holds NaN fails by name, the
    others are written byte for byte as when each is finished on its own."""
    from ikmr_cli.pipeline.outputs import output_paths
    from ikmr_cli.pipeline.windows import WindowSpec, num_windows

    monkeypatch.setattr(work, "_settings", replace(_settings(tmp_path / "together"), refine=refine))
    monkeypatch.setattr(work, "_kin", G1Kinematics())
    spec, rng = WindowSpec(64, 16), np.random.default_rng(0)
    clips = []
    for name in ("cmu_09_06_poses.npz", "cmu_02_01_walk_poses.npz", "cmu_01_01_poses.npz", "cmu_02_02_poses.npz"):
        root = work.prepare(motions_dir / "amass_like" / name)
        windows = rng.uniform(-0.2, 0.2, (num_windows(root.num_frames, spec), spec.length, ft.ROBOT_DIM))
        rel = Path(f"{len(clips)}_{name}")
        clips.append((work.Job(motions_dir / "amass_like" / name, rel, output_paths(rel, ("npz",))), root,
                      windows.astype(np.float32)))
    clips[1][2][0, 5, 3] = np.nan  # a NaN joint: rejected after the decode
    clips[2] = (clips[2][0], clips[2][1], clips[2][2][:-1])  # a window short: the decode refuses it
    records = work.finish_windows(clips, spec)
    assert [r.status for r in records] == ["ok", "failed", "failed", "ok"]
    assert "NaN" in records[1].error and str(clips[1][0].path) in records[1].error
    assert str(clips[2][0].path) in records[2].error
    monkeypatch.setattr(work, "_settings", replace(_settings(tmp_path / "alone"), refine=refine))
    for i in (0, 3):
        assert [r.status for r in work.finish_windows([clips[i]], spec)] == ["ok"]
        rel = clips[i][0].outputs["npz"]
        assert (tmp_path / "together" / rel).read_bytes() == (tmp_path / "alone" / rel).read_bytes(), rel
    assert not any((tmp_path / "together").glob("[12]_*"))


def test_a_group_converted_in_one_call_is_written_as_each_file_alone(tmp_path: Path, motions_dir: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """``convert_files``: a file that cannot be read fails by name, one that holds no motion comes back
    as skipped, and the others are written byte for byte as when each is converted on its own (their
    windows share the network's calls in the group)."""
    from ikmr_cli.pipeline.outputs import output_paths
    from ikmr_cli.pipeline.windows import WindowSpec

    torch.manual_seed(0)
    monkeypatch.setattr(work, "_kin", G1Kinematics())
    monkeypatch.setattr(work, "_model", IKMR().eval())
    broken, shape = tmp_path / "broken_poses.npz", tmp_path / "shape.npz"
    broken.write_bytes(b"not a zip")
    shape.write_bytes(b"")
    paths = [motions_dir / "amass_like" / "cmu_09_06_poses.npz", broken, shape,
             motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz", motions_dir / "amass_like" / "cmu_02_02_poses.npz"]
    jobs = [work.Job(p, Path(f"{i}_{p.name}"), output_paths(Path(f"{i}_{p.name}"), ("npz",))) for i, p in enumerate(paths)]
    spec = WindowSpec(64, 16)
    monkeypatch.setattr(work, "_settings", _settings(tmp_path / "together"))
    got = work.convert_files(jobs, spec, batch=8)
    assert isinstance(got[1], ClipFailure) and got[1].skipped
    assert got[0].status == "failed" and str(broken) in got[0].error
    assert [r.status for r in got[2:]] == ["ok"] * 3 and [r.source for r in got[2:]] == [str(jobs[i].rel) for i in (0, 3, 4)]
    monkeypatch.setattr(work, "_settings", _settings(tmp_path / "alone"))
    for i in (0, 3, 4):
        assert [r.status for r in work.convert_files([jobs[i]], spec, batch=1)] == ["ok"]
        rel = jobs[i].outputs["npz"]
        assert (tmp_path / "together" / rel).read_bytes() == (tmp_path / "alone" / rel).read_bytes(), rel


def test_the_skeleton_notice_is_said_once_per_run(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    """Clips with body shapes and no --body-model: one notice, though two workers read them."""
    from ikmr_cli.human import skeleton
    from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
    from ikmr_cli.synth.dataset import synthesize_dataset

    synthesize_dataset(tmp_path / "src", n_clips=6, seed=3, minutes=0.4, fps=60.0)
    skeleton._notice_approximation.cache_clear()  # as in a fresh `ikmr convert` process
    capfd.readouterr()
    ckpt = save_checkpoint(tmp_path / "rand.safetensors", IKMR(), window=64, overlap=16)
    summary = convert_dataset(tmp_path / "src", tmp_path / "out",
                              ConvertOptions(checkpoint=ckpt, progress=False, workers=2), echo=lambda _: None)
    assert summary.ok == 6
    assert capfd.readouterr().err.count(skeleton.APPROXIMATION) == 1
