"""The streaming converter on real clips: every format, mirrored tree, resumption, broken files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from mcap.reader import make_reader

from ikmr_cli.io.native import read_native
from ikmr_cli.model.checkpoint import CheckpointError, save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
from ikmr_cli.pipeline.manifest import MANIFEST_NAME
from ikmr_cli.pipeline.outputs import FORMATS, output_paths

CLIPS = ("amass_like/amp_humanoid_run_poses.npz", "amass_like/cmu_09_06_poses.npz",
         "amass_like/cmu_02_02_poses.npz")  # 41, 35 and 75 frames at 30 fps: two shorter than a window
BVH = "cmu_bvh/cmu_02_01_walk.bvh"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A randomly initialised model saved through the checkpoint API (the pipeline does not care)."""
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "rand.safetensors", IKMR(), window=64, overlap=16)


def _tree(motions_dir: Path, root: Path, names: tuple[str, ...]) -> Path:
    """A dataset tree of links to real clips (nothing copied): root/<folder>/<file>."""
    for name in names:
        link = root / name
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(motions_dir / name)
    return root


def test_every_format_mirrored_and_rerun_skips(motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    src = _tree(motions_dir, tmp_path / "src", (*CLIPS[:2], BVH))
    out = tmp_path / "out"
    opts = ConvertOptions(checkpoint=checkpoint, formats=FORMATS, progress=False, batch=8)
    summary = convert_dataset(src, out, opts, echo=lambda _: None)
    assert (summary.ok, summary.failed, summary.skipped) == (3, 0, 0)
    for name in (*CLIPS[:2], BVH):
        paths = {fmt: out / p for fmt, p in output_paths(Path(name), FORMATS).items()}
        assert all(p.is_file() for p in paths.values()), paths
        motion, prov = read_native(paths["npz"])
        assert prov["checkpoint_sha256"] and motion.fps == 30.0
        with np.load(paths["beyondmimic"], allow_pickle=False) as bm:
            assert sorted(bm.files) == sorted(["fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w",
                                               "body_lin_vel_w", "body_ang_vel_w"])
            t50 = bm["joint_pos"].shape[0]
            assert bm["fps"].tolist() == [50] and bm["body_quat_w"].shape == (t50, 30, 4)
            assert abs(t50 - 1 - (motion.num_frames - 1) * 50 / 30) < 1
        with open(paths["mcap"], "rb") as fh:
            stats = make_reader(fh).get_summary().statistics
        # /tf, /joint_states and the two contact topics: one message per frame each
        assert stats.message_count == 4 * motion.num_frames and motion.contacts.shape == (motion.num_frames, 2)
        assert np.loadtxt(paths["csv"], delimiter=",").reshape(-1, 36).shape[0] == motion.num_frames
    records = [json.loads(line) for line in (out / MANIFEST_NAME).read_text().splitlines()]
    assert sorted(r["source"] for r in records) == sorted((*CLIPS[:2], BVH))
    assert all(r["status"] == "ok" and r["frames"] > 0 and len(r["outputs"]) == len(FORMATS) for r in records)
    stamp = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != MANIFEST_NAME}

    again = convert_dataset(src, out, opts, echo=lambda _: None)
    assert (again.ok, again.failed, again.skipped) == (0, 0, 3)
    assert stamp == {p: p.stat().st_mtime_ns for p in stamp}
    changed = convert_dataset(src, out, ConvertOptions(checkpoint=checkpoint, formats=("npz",), progress=False),
                              echo=lambda _: None)
    assert changed.ok == 3  # other options: redone


def test_broken_files_are_named_and_the_rest_convert(motions_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    src = _tree(motions_dir, tmp_path / "src", CLIPS[:2])
    (src / "amass_like" / "garbage_poses.npz").write_bytes(b"not a zip at all")
    np.savez(src / "amass_like" / "nokeys_poses.npz", foo=np.zeros(3))
    summary = convert_dataset(src, tmp_path / "out", ConvertOptions(checkpoint=checkpoint, progress=False),
                              echo=lambda _: None)
    assert (summary.ok, summary.failed) == (2, 2)
    errors = {r.source: r.error for r in summary.records if r.status == "failed"}
    assert set(errors) == {"amass_like/garbage_poses.npz", "amass_like/nokeys_poses.npz"}
    assert all(str(src / s) in e and "\n" not in e for s, e in errors.items())
    assert not list((tmp_path / "out").rglob("garbage*")) and not list((tmp_path / "out").rglob(".*.tmp"))


def test_short_clip_and_batch_size_do_not_change_the_result(motions_dir: Path, checkpoint: Path,
                                                            tmp_path: Path) -> None:
    src = _tree(motions_dir, tmp_path / "src", CLIPS)
    outs = []
    for batch in (1, 5):
        out = tmp_path / f"out{batch}"
        s = convert_dataset(src, out, ConvertOptions(checkpoint=checkpoint, progress=False, batch=batch),
                            echo=lambda _: None)
        assert s.ok == 3
        outs.append(out)
    short, _ = read_native(outs[0] / "amass_like" / "amp_humanoid_run_poses.npz")
    assert short.num_frames == 41  # shorter than one window
    for name in CLIPS:
        a, _ = read_native(outs[0] / output_paths(Path(name), ("npz",))["npz"])
        b, _ = read_native(outs[1] / output_paths(Path(name), ("npz",))["npz"])
        np.testing.assert_allclose(a.dof_pos, b.dof_pos, atol=1e-5)
        np.testing.assert_allclose(a.root_pos, b.root_pos, atol=1e-5)


def test_the_network_in_the_workers_or_in_this_process_writes_the_same_bytes(
        motions_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a CPU the workers hold the network (each converts whole files); with a GPU it stays in the
    converter's process and the clips travel to it and back (run here on the CPU): the same files, byte
    for byte. The shipped model: a random one's output hides the rounding that batch sizes bring."""
    src = _tree(motions_dir, tmp_path / "src", (*CLIPS, BVH))
    opts = ConvertOptions(progress=False, batch=64, formats=("npz", "beyondmimic"))
    assert convert_dataset(src, tmp_path / "workers", opts, echo=lambda _: None).ok == 4
    monkeypatch.setattr(ConvertOptions, "model_in_workers", property(lambda _: False))
    assert convert_dataset(src, tmp_path / "here", opts, echo=lambda _: None).ok == 4
    files = sorted(p.relative_to(tmp_path / "here") for p in (tmp_path / "here").rglob("*.npz"))
    assert len(files) == 8
    for rel in files:
        assert (tmp_path / "here" / rel).read_bytes() == (tmp_path / "workers" / rel).read_bytes(), rel


@pytest.mark.parametrize("method", ["ik", "direct"])
def test_teacher_methods_write_the_same_tree(motions_dir: Path, tmp_path: Path, method: str) -> None:
    src = _tree(motions_dir, tmp_path / "src", CLIPS[:1])
    out = tmp_path / "out"
    summary = convert_dataset(src, out, ConvertOptions(method=method, progress=False, workers=1, formats=("npz", "csv")),
                              echo=lambda _: None)
    assert (summary.ok, summary.failed) == (1, 0)
    motion, prov = read_native(out / CLIPS[0])
    assert motion.num_frames == 41 and prov["checkpoint_sha256"] == method
    assert (out / CLIPS[0]).with_suffix(".csv").is_file()


def test_missing_checkpoint_is_one_clear_error(motions_dir: Path, tmp_path: Path) -> None:
    src = _tree(motions_dir, tmp_path / "src", CLIPS[:1])
    with pytest.raises(CheckpointError, match="nope.safetensors: checkpoint not found"):
        convert_dataset(src, tmp_path / "out", ConvertOptions(checkpoint=tmp_path / "nope.safetensors"))


def test_a_folder_without_motions_is_one_clear_error(tmp_path: Path, checkpoint: Path) -> None:
    (tmp_path / "src" / "empty").mkdir(parents=True)
    (tmp_path / "src" / "notes.txt").write_text("no motions here")
    with pytest.raises(FileNotFoundError, match="src: no motion files"):
        convert_dataset(tmp_path / "src", tmp_path / "out", ConvertOptions(checkpoint=checkpoint, progress=False))


def test_an_unusable_device_is_refused_up_front() -> None:
    with pytest.raises(ValueError, match="device 'tpu'|unknown device"):
        ConvertOptions(device="tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA GPU"):
            ConvertOptions(device="cuda")
    ConvertOptions(method="ik", device="cuda")  # the teacher does not use the device


def test_filter_option_writes_filtered_clips_with_their_figures(motions_dir: Path, tmp_path: Path) -> None:
    from ikmr_cli.physics.checks import check_trajectory

    src = _tree(motions_dir, tmp_path / "src", ("amass_like/cmu_07_03_poses.npz",))
    plain = convert_dataset(src, tmp_path / "plain", ConvertOptions(method="direct", progress=False), echo=lambda _: None)
    opts = ConvertOptions(method="direct", progress=False, filter=True)
    summary = convert_dataset(src, tmp_path / "filtered", opts, echo=lambda _: None)
    assert summary.ok == 1 and plain.ok == 1
    rec = summary.records[0]
    assert rec.filter["residual_bw_mean"] >= 0 and rec.filter["deviation_cm_mean"] < 25
    name = output_paths(Path("amass_like/cmu_07_03_poses.npz"), ("npz",))["npz"]
    before = check_trajectory(read_native(tmp_path / "plain" / name)[0]).series["residual_bw"]
    after = check_trajectory(read_native(tmp_path / "filtered" / name)[0]).series["residual_bw"]
    assert after.mean() < 0.5 * before.mean()
    # --filter changes what is written: a rerun of the other setting is not taken for done
    assert plain.records[0].options != rec.options


def test_a_clip_the_filter_loses_is_written_unfiltered_and_named(tmp_path: Path) -> None:
    from ikmr_cli.physics.filter import FilterConfig
    from ikmr_cli.pipeline.work import Job, _filtered
    from ikmr_cli.robot.g1 import load_mj_model
    from ikmr_cli.robot.motion import RobotMotion

    q = load_mj_model().key("home").qpos
    motion = RobotMotion(30.0, np.tile(q[:3], (30, 1)), np.tile(q[3:7], (30, 1)), np.tile(q[7:], (30, 1)), "x")
    motion.root_pos[10:, 0] += 2.0
    job = Job(tmp_path / "jump.npz", Path("jump.npz"), {})
    out, arrays, figures = _filtered(job, motion, {"a": np.zeros(1)}, FilterConfig())
    assert out is motion and arrays == {"a": np.zeros(1)}
    assert "jump.npz" in figures["lost"] and "frame 10" in figures["lost"]
