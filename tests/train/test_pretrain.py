from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.train.dataset import PairsError, WindowSampler, load_pairs, read_holdout
from ikmr_cli.train.losses import LossWeights
from ikmr_cli.train.pretrain import PretrainConfig, pretrain
from ikmr_cli.robot.g1 import load_spec

FAST = dict(batch=16, val_every=20, val_windows=32, save_every=1000, device="cpu")


def test_dataset_windows(tiny_pairs):
    clips = load_pairs(tiny_pairs, load_spec())
    assert len(clips) == 10
    sampler = WindowSampler(clips, 64)
    import numpy as np

    b = sampler.sample(8, np.random.default_rng(0))
    assert b.xa.shape == (8, 64, 137) and b.yb.shape == (8, 64, 40) and b.sa.shape == (8, 22, 3)
    assert len(sampler.tiles().xa) >= len(clips)


def test_holdout_parsing(tmp_path):
    f = tmp_path / "h.txt"
    f.write_text("# comment\nclip01\n\nclip02  # why\n")
    assert read_holdout(str(f)) == ("clip01", "clip02")
    assert read_holdout("a, b") == ("a", "b")


def test_bad_pair_file_is_named(tmp_path, tiny_pairs):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "index.jsonl").write_text(json.dumps({"id": "x"}) + "\n")
    (bad / "x.npz").write_bytes(b"not an npz")
    with pytest.raises(PairsError, match="x.npz"):
        load_pairs(bad, load_spec())


def test_training_lowers_the_loss_and_resumes(tiny_pairs, tmp_path):
    out = tmp_path / "run"
    cfg = PretrainConfig(steps=60, holdout=("clip09",), **FAST)
    ckpt = pretrain(tiny_pairs, out, cfg, progress=False, command="test")
    card = json.loads(ckpt.with_suffix(".json").read_text())
    curve = card["curve"]
    assert card["training"]["steps"] == 60 and card["training"]["data"]["heldout_clips"] == ["clip09"]
    assert curve[-1]["total"] < 0.7 * curve[0]["total"]
    assert curve[-1]["val_cross"] < curve[0]["val_cross"]
    assert "val_joint_rmse_deg" in card["metrics"]
    assert (out / "ikmr_g1_curve.png").read_bytes()[:4] == b"\x89PNG"
    # resume: continues from step 60 to 80 with the optimizer state, the curve extended
    pretrain(tiny_pairs, out, PretrainConfig(steps=80, holdout=("clip09",), **FAST), progress=False)
    card2 = json.loads(ckpt.with_suffix(".json").read_text())
    assert card2["training"]["steps"] == 80
    assert [c["step"] for c in card2["curve"]][: len(curve)] == [c["step"] for c in curve]
    model, _ = load_checkpoint(ckpt)
    assert model is not None


def test_resume_is_deterministic(tiny_pairs, tmp_path):
    """30 steps + 30 resumed steps give the same weights as 60 straight steps."""
    import torch

    cfg = dict(holdout=(), **FAST)
    pretrain(tiny_pairs, tmp_path / "a", PretrainConfig(steps=30, **cfg), progress=False)
    a = pretrain(tiny_pairs, tmp_path / "a", PretrainConfig(steps=60, **cfg), progress=False)
    b = pretrain(tiny_pairs, tmp_path / "b", PretrainConfig(steps=60, **cfg), progress=False)
    ma, mb = load_checkpoint(a)[0].state_dict(), load_checkpoint(b)[0].state_dict()
    assert all(torch.allclose(ma[k], mb[k], atol=1e-5) for k in ma)


def test_ablation_switches_terms_off(tiny_pairs, tmp_path):
    w = LossWeights(recon_a=0, cycle=0, align=0)
    ckpt = pretrain(tiny_pairs, tmp_path / "abl", PretrainConfig(steps=10, weights=w, **FAST), progress=False)
    last = json.loads(ckpt.with_suffix(".json").read_text())["curve"][-1]
    assert "cross" in last and "recon_b" in last and "align" not in last and "recon_a" not in last


def test_cli_train_and_latent(tiny_pairs, tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    res = runner.invoke(app, ["train", str(tiny_pairs), str(out), "--steps", "20", "--batch", "8",
                              "--holdout", "clip08,clip09", "--device", "cpu"])
    assert res.exit_code == 0, res.output
    png = tmp_path / "corr.png"
    res = runner.invoke(app, ["latent", str(out / "ikmr_g1.safetensors"), str(tiny_pairs), "--out", str(png),
                              "--clips", "6"])
    assert res.exit_code == 0, res.output
    assert "mean diagonal" in res.output and png.is_file()
    res = runner.invoke(app, ["train", str(tmp_path / "nowhere"), str(out)])
    assert res.exit_code == 1 and "index.jsonl" in res.output
