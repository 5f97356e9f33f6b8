"""The one inference path (``pipeline.infer``), the guard, and the converter's IK fallback."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ikmr_cli.io.native import read_native
from ikmr_cli.io.readers import read_motion
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint, save_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.pipeline import guard
from ikmr_cli.pipeline.convert import ConvertOptions, convert_dataset
from ikmr_cli.pipeline.infer import decode_clip, levelled_goals, prepare_clip, retarget_clips, transfer_batch
from ikmr_cli.pipeline.manifest import MANIFEST_NAME
from ikmr_cli.pipeline.windows import WindowPacker, WindowSpec
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.post import CONTACT_BAND_M, ground_aligned_arrays, grounded_body_positions, sole_heights
from ikmr_cli.robot.refine import RefineConfig, refine
from ikmr_cli.teacher import retarget_ik
from ikmr_cli.teacher.scaling import KEY_LINKS, KEY_NAMES

KIN = G1Kinematics()
CLIPS = ("amass_like/amp_humanoid_run_poses.npz", "amass_like/cmu_09_06_poses.npz",
         "cmu_bvh/cmu_02_01_walk.bvh")  # 41, 35 and 86 frames at 30 fps


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "seeded.safetensors", IKMR(), window=64, overlap=16)


def test_retarget_clips_is_the_stages_by_hand(checkpoint: Path, motions_dir: Path) -> None:
    """One clip by hand (features, windows, transfer, stitch, decode, limits, refine, ground) equals the
    batched path over several clips; the guard measures what its functions measure."""
    model, card = load_checkpoint(checkpoint)
    motions = [read_motion(motions_dir / c, fps=ft.MODEL_FPS) for c in CLIPS]
    got = retarget_clips(model, card, motions, KIN, batch=3)
    clip = prepare_clip(motions[2])
    spec = WindowSpec(64, 16)
    packer = WindowPacker(batch=1024, spec=spec)
    packer.add(0, clip.xa, clip.root.static)
    windows = np.concatenate([transfer_batch(model, b) for b in packer.flush()])
    decoded = decode_clip(windows, clip, spec, KIN)
    network = grounded_body_positions([decoded], KIN, CONTACT_BAND_M, [clip.flight])[0]
    goals = levelled_goals(clip, network, decoded.fps, KIN, RefineConfig())
    refined = refine([decoded], [goals], [clip.planted], KEY_NAMES, KIN, toes=[clip.toes])[0]
    motion, arrays = ground_aligned_arrays([replace(refined, contacts=clip.contacts)], KIN, CONTACT_BAND_M,
                                           [clip.flight])[0]
    # float32 solves batched with other clips' frames round differently, and a capsule pair at the edge
    # of its live band may then be live in one and not the other: equal to 0.1 degree and 1 mm
    np.testing.assert_allclose(got[2].motion.dof_pos, motion.dof_pos, atol=2e-3)
    np.testing.assert_allclose(got[2].motion.root_pos, motion.root_pos, atol=1e-3)
    np.testing.assert_array_equal(got[2].arrays["contacts"], clip.contacts)
    assert sole_heights(motion, KIN).min() > -1e-4  # grounded frame by frame: never below the floor
    norm = ft.FeatureNorm.from_dict(card["normalisation"])
    report = got[2].guard
    assert report.outlier_share == pytest.approx(guard.outlier_share(clip.xa, norm, 6.0))
    # the guard judges the network's own output (grounded, not refined)
    raw, _ = ground_aligned_arrays([decode_clip(windows, clip, spec, KIN)], KIN, CONTACT_BAND_M, [clip.flight])[0]
    assert report.key_body_m == pytest.approx(
        guard.key_body_distance(_fk_positions(raw), KIN.body_names, clip.targets), rel=1e-3)


def _fk_positions(motion) -> np.ndarray:
    from ikmr_cli.robot.post import body_poses

    return body_poses(motion, KIN)[0]


def test_guard_measures_and_verdict() -> None:
    norm = ft.FeatureNorm.identity()
    xa = np.zeros((10, ft.HUMAN_DIM))
    xa[0, :7] = 7.0  # 7 of 1370 values beyond 6 sigma
    assert guard.outlier_share(xa, norm, 6.0) == pytest.approx(7 / xa.size)
    targets = np.zeros((10, len(KEY_LINKS), 3))
    bodies = np.zeros((10, len(KIN.body_names), 3))
    bodies[..., 2] = 0.3  # every body 30 cm above its target
    report = guard.assess(xa, norm, bodies, KIN.body_names, targets)
    assert report.key_body_m == pytest.approx(0.3) and not report.ok and "30.0 cm" in report.reason
    near = guard.assess(np.zeros_like(xa), norm, bodies * 0.1, KIN.body_names, targets)
    assert near.ok and near.to_dict()["reason"] is None
    xa[:, :50] = 9.0
    assert "beyond 6 sigma" in guard.assess(xa, norm, bodies * 0.1, KIN.body_names, targets).reason


def _link(motions_dir: Path, root: Path, names: tuple[str, ...]) -> Path:
    for name in names:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).symlink_to(motions_dir / name)
    return root


def test_the_converter_writes_what_retarget_clips_gives(checkpoint: Path, motions_dir: Path, tmp_path: Path) -> None:
    """``ikmr convert`` runs the same path in its processes: the same joint angles and root, and the same
    guard measures in the manifest (``--fallback none`` keeps an untrained model's output)."""
    src = _link(motions_dir, tmp_path / "src", CLIPS)
    opts = ConvertOptions(checkpoint=checkpoint, progress=False, batch=4, fallback="none")
    summary = convert_dataset(src, tmp_path / "out", opts, echo=lambda _: None)
    assert summary.ok == len(CLIPS)
    model, card = load_checkpoint(checkpoint)
    expect = retarget_clips(model, card, [read_motion(motions_dir / c, fps=ft.MODEL_FPS) for c in CLIPS], KIN)
    records = {json.loads(line)["source"]: json.loads(line) for line in (tmp_path / "out" / MANIFEST_NAME).open()}
    for name, want in zip(CLIPS, expect, strict=True):
        motion, _ = read_native(tmp_path / "out" / Path(name).with_suffix(".npz"))
        np.testing.assert_allclose(motion.dof_pos, want.motion.dof_pos, atol=1e-5)
        np.testing.assert_allclose(motion.root_pos, want.motion.root_pos, atol=1e-5)
        rec = records[name]
        assert rec["fallback"] is None
        assert rec["guard"]["key_body_m"] == pytest.approx(want.guard.key_body_m, abs=1e-4)


def test_a_rejected_clip_is_redone_by_ik_and_named(checkpoint: Path, motions_dir: Path, tmp_path: Path) -> None:
    """An untrained network's output is far from the keypoints: with the default ``--fallback ik`` the
    clip is written from the IK teacher, and its record says so and why."""
    name = CLIPS[0]
    src = _link(motions_dir, tmp_path / "src", (name,))
    summary = convert_dataset(src, tmp_path / "out", ConvertOptions(checkpoint=checkpoint, progress=False),
                              echo=lambda _: None)
    rec = summary.records[0]
    assert rec.status == "ok" and rec.fallback == "ik" and "key bodies" in rec.guard["reason"]
    motion, prov = read_native(tmp_path / "out" / Path(name).with_suffix(".npz"))
    assert prov["fallback"] == "ik"
    teacher = retarget_ik(read_motion(motions_dir / name, fps=ft.MODEL_FPS))
    np.testing.assert_allclose(motion.dof_pos, teacher.dof_pos, atol=1e-5)
