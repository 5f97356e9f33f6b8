from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model, load_spec
from ikmr_cli.train.dataset import Augment, PairsError, WindowSampler, load_pairs, read_holdout
from ikmr_cli.train.losses import EE_STRIDE, Batch, EndEffectorFK, LossWeights, pretrain_losses
from ikmr_cli.train.pretrain import PretrainConfig, RunState, load_resume, pretrain, save_resume

# the tiny set's robot is an arbitrary function of the human: its mirror image is not a retarget
FAST = dict(batch=8, val_every=10, val_windows=16, save_every=1000, device="cpu", root_noise_stds=(), augment=Augment())


def test_dataset_windows(tiny_pairs):
    clips = load_pairs(tiny_pairs, load_spec())
    assert len(clips) == 10
    sampler = WindowSampler(clips, 64)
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
    cfg = PretrainConfig(steps=40, holdout=("clip09",), **FAST)
    ckpt = pretrain(tiny_pairs, out, cfg, progress=False, command="test")
    card = json.loads(ckpt.with_suffix(".json").read_text())
    curve = card["curve"]
    assert card["training"]["steps"] == 40 and card["training"]["data"]["heldout_clips"] == ["clip09"]
    assert curve[-1]["total"] < 0.7 * curve[0]["total"]
    assert curve[-1]["val_cross"] < curve[0]["val_cross"]
    assert "val_joint_rmse_deg" in card["metrics"]
    assert (out / "ikmr_g1_curve.png").read_bytes()[:4] == b"\x89PNG"
    # resume: continues from step 40 to 50 with the optimizer state, the curve extended
    pretrain(tiny_pairs, out, PretrainConfig(steps=50, holdout=("clip09",), **FAST), progress=False)
    card2 = json.loads(ckpt.with_suffix(".json").read_text())
    assert card2["training"]["steps"] == 50 and card2["curve"][-1]["step"] == 50
    assert [c["step"] for c in card2["curve"]][: len(curve)] == [c["step"] for c in curve]
    model, _ = load_checkpoint(ckpt)
    assert model is not None


def test_optimizer_state_round_trip(tmp_path):
    model = IKMR()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    model.enc_a.conv1.weight.sum().backward()
    opt.step()
    rng = np.random.default_rng(3)
    rng.normal()
    save_resume(tmp_path, opt, RunState(step=7, elapsed_s=1.5, curve=[{"step": 7}]), rng, PretrainConfig())
    opt2 = torch.optim.AdamW(model.parameters(), lr=1e-3)
    rng2 = np.random.default_rng(0)
    state = load_resume(tmp_path, opt2, rng2)
    assert state.step == 7 and state.curve == [{"step": 7}]
    assert rng2.normal() == rng.normal()
    a, b = opt.state_dict()["state"][0], opt2.state_dict()["state"][0]
    assert torch.equal(a["exp_avg"], b["exp_avg"]) and torch.equal(a["exp_avg_sq"], b["exp_avg_sq"])


def test_ablation_switches_terms_off(tiny_pairs, tmp_path):
    w = LossWeights(recon_a=0, cycle=0, align=0)
    ckpt = pretrain(tiny_pairs, tmp_path / "abl", PretrainConfig(steps=10, weights=w, **FAST), progress=False)
    last = json.loads(ckpt.with_suffix(".json").read_text())["curve"][-1]
    assert "cross" in last and "recon_b" in last and "align" not in last and "recon_a" not in last


def test_cli_train_and_latent(tiny_pairs, tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    res = runner.invoke(app, ["train", str(tiny_pairs), str(out), "--steps", "5", "--batch", "4",
                              "--holdout", "clip08,clip09", "--device", "cpu"])
    assert res.exit_code == 0, res.output
    png = tmp_path / "corr.png"
    res = runner.invoke(app, ["latent", str(out / "ikmr_g1.safetensors"), str(tiny_pairs), "--out", str(png),
                              "--clips", "6"])
    assert res.exit_code == 0, res.output
    assert "mean diagonal" in res.output and png.is_file()
    res = runner.invoke(app, ["train", str(tmp_path / "nowhere"), str(out)])
    assert res.exit_code == 2 and "index.jsonl" in res.output  # an unusable input (errors.EXIT_USAGE)


def test_end_effector_term_runs(tiny_pairs, tmp_path):
    w = LossWeights(ee=1.0)
    ckpt = pretrain(tiny_pairs, tmp_path / "ee", PretrainConfig(steps=3, weights=w, **FAST), progress=False)
    last = json.loads(ckpt.with_suffix(".json").read_text())["curve"][-1]
    assert np.isfinite(last["ee"]) and last["ee"] > 0


HANDS_AND_FEET = ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link")


def _mujoco_end_effectors(dof: np.ndarray) -> np.ndarray:
    """Hand and foot positions (N, 4, 3) of joint angles (N, 29) with the pelvis at the origin, by MuJoCo."""
    model = load_mj_model(scene=False)
    data = mujoco.MjData(model)
    adr = [model.jnt_qposadr[model.joint(name).id] for name in DOF_ORDER]
    bodies = [model.body(name).id for name in HANDS_AND_FEET]
    out = []
    for q in dof:
        data.qpos[:] = 0.0
        data.qpos[3], data.qpos[adr] = 1.0, q
        mujoco.mj_kinematics(model, data)
        out.append(data.xpos[bodies].copy())
    return np.array(out)


def test_end_effector_loss_is_the_hand_and_foot_distance():
    """The ee term is zero for a prediction equal to the target, and for an elbow and a knee turned by
    known angles it is the mean squared distance of MuJoCo's hands and feet, on every EE_STRIDE-th frame;
    a change of a non-joint channel does not enter it."""
    torch.manual_seed(0)
    spec, rng = load_spec(), np.random.default_rng(0)
    b, t = 2, 16
    dof = rng.uniform(spec.lower + 0.2 * (spec.upper - spec.lower), spec.upper - 0.2 * (spec.upper - spec.lower),
                      (b, t, ft.NUM_DOF))
    yb = rng.normal(size=(b, t, ft.ROBOT_DIM))
    yb[..., ft.R_DOF] = 2.0 * (dof - spec.lower) / (spec.upper - spec.lower) - 1.0
    batch = Batch(torch.randn(b, t, ft.HUMAN_DIM), torch.as_tensor(yb, dtype=torch.float32), 0.1 * torch.randn(b, 22, 3))
    model = IKMR()
    target = model.norm_b(batch.yb)
    w = LossWeights(recon_a=0, recon_b=0, align=0, cycle=0, cross=0, ee=1.0)
    ee = EndEffectorFK()

    def ee_loss(pred: torch.Tensor) -> float:
        model.decode_b = lambda z, frames: pred  # the decoder's output, as given
        with torch.no_grad():
            return float(pretrain_losses(model, batch, w, ee)["ee"])

    assert ee_loss(target) < 1e-12
    other = target.clone()
    other[:, ft.R_HEIGHT] += 0.5
    assert ee_loss(other) < 1e-12
    turned, moved = target.clone(), dof.copy()
    for joint, angle in (("left_elbow_joint", 0.3), ("right_knee_joint", -0.2)):
        j = DOF_ORDER.index(joint)
        moved[..., j] += angle
        turned[:, j] += 2.0 * angle / (spec.upper[j] - spec.lower[j])
    frames = slice(None, None, EE_STRIDE)
    before = _mujoco_end_effectors(dof[:, frames].reshape(-1, ft.NUM_DOF))
    after = _mujoco_end_effectors(moved[:, frames].reshape(-1, ft.NUM_DOF))
    expected = float(np.mean((after - before) ** 2))
    assert expected > 1e-4
    assert ee_loss(turned) == pytest.approx(expected, rel=1e-3)


def test_root_noise_augmentation(tiny_pairs):
    """Noisy copies differ from the clean features only in the root channels, by the noise's size, and the
    sampler mixes them in at the requested rate."""
    spec = load_spec()
    clean = load_pairs(tiny_pairs, spec)
    noisy = load_pairs(tiny_pairs, spec, noise_stds=(0.05,), seed=3)
    c, n = clean[0], noisy[0]
    assert n.xa_noisy.shape == (1, *c.xa.shape)
    diff = np.abs(n.xa_noisy[0] - c.xa).max(axis=0)
    assert np.all(diff[ft.H_ROT] < 1e-6)  # joint rotations untouched
    height = n.xa_noisy[0][:, ft.H_HEIGHT] - c.xa[:, ft.H_HEIGHT]
    assert 0.03 < np.std(height) < 0.07  # the root height carries the 5 cm noise
    again = load_pairs(tiny_pairs, spec, noise_stds=(0.05,), seed=3)[0]
    np.testing.assert_array_equal(again.xa_noisy, n.xa_noisy)  # seeded
    sampler = WindowSampler(noisy, 16, noise_prob=1.0)
    batch = sampler.sample(32, np.random.default_rng(0))
    plain = WindowSampler(clean, 16).sample(32, np.random.default_rng(0))
    assert torch.equal(batch.yb, plain.yb)  # targets stay clean
    assert not torch.allclose(batch.xa[..., ft.H_HEIGHT], plain.xa[..., ft.H_HEIGHT])


def test_augmented_copies(tiny_pairs):
    """Each clip is followed by its mirror image, a copy with other trunk and arm lengths (the robot label
    kept) and a copy played at another speed (both sides resampled, the same frame count)."""
    spec = load_spec()
    plain = load_pairs(tiny_pairs, spec, ["clip00"])
    clips = load_pairs(tiny_pairs, spec, ["clip00"], augment=Augment(mirror=True, bodies=1, speeds=1))
    assert [c.id for c in clips] == ["clip00", "clip00~mirror", "clip00~body0", "clip00~speed0"]
    orig, mirror, body, speed = clips
    np.testing.assert_array_equal(orig.xa, plain[0].xa)
    np.testing.assert_array_equal(body.yb, orig.yb)
    assert not np.allclose(body.xa, orig.xa) and not np.allclose(mirror.yb, orig.yb)
    assert len(speed.xa) == len(speed.yb) and 0.75 < len(speed.xa) / len(orig.xa) < 1.3
    assert len(speed.xa) != len(orig.xa)
