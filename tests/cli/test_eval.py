from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli import metrics
from ikmr_cli.cli import app
from ikmr_cli.evaluate.robustness import key_joint_positions, noisy_root
from ikmr_cli.evaluate.runner import checkpoint_method, load_clips, retarget
from ikmr_cli.evaluate.suite import latent_pairs
from ikmr_cli.model.latent import latent_correlation
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.teacher import retarget_ik
from ikmr_cli.teacher.pairs import build_pairs
from ikmr_cli.train.pretrain import PretrainConfig, pretrain

CLIPS = ("amp_humanoid_run_poses", "amp_humanoid_walk_poses")  # 41 and 77 frames at 30 fps
SECTIONS = ("## Data", "## Methods", "## Throughput", "## Smoothness (paper Table 2)", "## Robustness to root noise",
            "## Seams", "## Key-body error against the IK teacher", "## Joint limits", "## Feasibility checks",
            "## Assistance needed in the tracker", "## Latent correlation")


@pytest.fixture(scope="module")
def evaluated(motions_dir, tmp_path_factory):
    """A tiny checkpoint (a few steps on the pairs of two real clips) evaluated on the same two clips; the
    module runs in its folder (MuJoCo logs an unstable simulation into the working directory)."""
    root = tmp_path_factory.mktemp("eval")
    src = root / "src"
    src.mkdir()
    for cid in CLIPS:
        (src / f"{cid}.npz").symlink_to(motions_dir / "amass_like" / f"{cid}.npz")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)
        build_pairs(src, root / "pairs", fps=30.0)
        cfg = PretrainConfig(name="tiny", steps=3, batch=8, val_every=100, save_every=1000, device="cpu")
        ckpt = pretrain(root / "pairs", root / "model", cfg, progress=False)
        args = ["eval", str(ckpt), "--data", str(src), "--out", str(root / "out"), "--noise", "0,0.05",
                "--cache", str(root / "cache")]
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0, res.output
        yield root, ckpt, args, res.output


def test_report_has_every_section_and_figure(evaluated):
    root, ckpt, args, output = evaluated
    md = (root / "out" / "evaluation.md").read_text()
    for section in SECTIONS:
        assert section in md, section
    assert "ikmr " + " ".join(args[:-2]) + " --seed 0\n" in md  # the command that reruns it
    assert "| IK (mink) |" in md and "| tiny |" in md
    for png in ("robustness.png", "latent_tiny.png"):
        assert (root / "out" / png).read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in output and "tiny:" in output


def test_numbers_are_the_metrics_on_the_same_arrays(evaluated, motions_dir):
    root, ckpt, _, _ = evaluated
    ev = json.loads((root / "out" / "evaluation.json").read_text())
    assert [m["name"] for m in ev["methods"]] == ["IK (mink)", "tiny"] and ev["noises"] == [0.0, 0.05]
    q = {r["method"]: r for r in ev["quality"]}
    kin = G1Kinematics()
    clips = load_clips(root / "src")
    method = checkpoint_method(ckpt)
    ik = [retarget_ik(c.motion) for c in clips]
    ours = retarget(method, [c.motion for c in clips], kin)
    for clip, a, b in zip(clips, ik, ours, strict=True):
        assert q["IK (mink)"]["per_clip"][clip.id]["mean_jerk_rad_s3"] == metrics.mean_joint_jerk(a.dof_pos, 30.0)
        assert q["tiny"]["per_clip"][clip.id]["mean_acc_rad_s2"] == metrics.mean_joint_acceleration(b.dof_pos, 30.0)
    assert q["tiny"]["frames_per_s"] > 0 and q["IK (mink)"]["key_body_mean_cm"] is None
    # robustness: the tiny model on the 5 cm noisy walk, recomputed from the same seeded noise
    walk = clips[1]
    noisy = retarget(method, [noisy_root(walk.motion, 0.05, 0, walk.id)], kin)[0]
    point = next(p for p in ev["robustness"] if p["method"] == "tiny" and p["noise"] == 0.05)
    clean_pos, pos = key_joint_positions(ours[1], kin), key_joint_positions(noisy, kin)
    assert np.isclose(point["per_clip"][walk.id]["akte_m"], metrics.akte(clean_pos, pos), rtol=1e-4)  # float32 batches
    assert np.isclose(point["per_clip"][walk.id]["mkja"], metrics.mkja(pos, 30.0), rtol=1e-4)
    report = latent_correlation(method.model, latent_pairs(clips, ik, kin))
    assert np.isclose(ev["latent"]["tiny"]["mean_diagonal"], report.mean_diagonal)
    md = (root / "out" / "evaluation.md").read_text()
    assert f"{100 * point['akte_m']:.2f}" in md and f"{q['tiny']['mean_jerk_rad_s3']:.1f}" in md


def test_rerun_reads_the_cache_and_agrees(evaluated):
    root, _, args, _ = evaluated
    first = json.loads((root / "out" / "evaluation.json").read_text())["robustness"]
    assert len(list((root / "cache").glob("*.npz"))) == 4  # 2 methods x 2 clips x 1 noisy std
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads((root / "out" / "evaluation.json").read_text())["robustness"] == first


def test_bad_inputs_get_one_line(tmp_path, evaluated):
    root, ckpt, _, _ = evaluated
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "no.safetensors"), "--data", str(root / "src")])
    assert res.exit_code == 2 and "no.safetensors: checkpoint not found" in res.output
    res = CliRunner().invoke(app, ["eval", str(ckpt), "--data", str(tmp_path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and f"{tmp_path}: no motion clips" in res.output
    res = CliRunner().invoke(app, ["eval", str(ckpt), "--data", str(root / "src"), "--noise", "a,b"])
    assert res.exit_code == 2
