"""The MuJoCo tracker: standing is free, floating costs body weight, bounds hold, datasets resume."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.physics.track_dataset import track_dataset
from ikmr_cli.physics.tracker import TrackerConfig, assist_wrench, track, tracker_for
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion

PROVENANCE = {"source": "test", "ikmr_version": "test", "checkpoint_sha256": "none"}


def home(seconds: float = 1.5, fps: float = 30.0) -> RobotMotion:
    """The MJCF's home keyframe held still."""
    model = load_mj_model()
    qpos = model.key("home").qpos
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in DOF_ORDER]
    t = round(seconds * fps)
    return RobotMotion(
        fps,
        np.tile(qpos[:3], (t, 1)),
        np.tile(qpos[3:7], (t, 1)),
        np.tile(qpos[model.jnt_qposadr[joints]], (t, 1)),
    )


def floating(seconds: float = 1.5) -> RobotMotion:
    """Pelvis 0.5 m above the standing height, legs straight: no foot can bear the weight."""
    ref = home(seconds)
    dof = ref.dof_pos.copy()
    dof[:, :12] = 0.0
    return replace(ref, root_pos=ref.root_pos + [0.0, 0.0, 0.5], dof_pos=dof)


def test_standing_needs_no_assist() -> None:
    ref = home()
    result = track(ref)
    stats = result.stats()
    assert stats.mean_force_bw < 0.01 and stats.peak_force_bw < 0.02
    assert stats.mean_torque < 1.0
    assert stats.mean_joint_err < 0.005 and stats.mean_body_err < 0.005
    assert result.motion.dof_pos.shape == ref.dof_pos.shape
    np.testing.assert_allclose(result.motion.dof_pos[0], ref.dof_pos[0])
    assert tracker_for(TrackerConfig()).model.opt.timestep <= 0.005


def test_inverse_dynamics_feedforward_is_what_holds_the_pose() -> None:
    with_ff = track(home()).stats()
    pd_only = track(home(), TrackerConfig(inverse_dynamics=False)).stats()
    assert pd_only.mean_joint_err > 10 * with_ff.mean_joint_err
    assert pd_only.mean_force_bw > with_ff.mean_force_bw


def test_floating_pelvis_needs_body_weight() -> None:
    stats = track(floating()).stats()
    assert stats.mean_force_bw > 0.9
    assert stats.mean_body_err < 0.05  # the assist holds it where the reference is


def test_feet_deep_in_floor_need_large_assist() -> None:
    ref = home()
    sunk = replace(ref, root_pos=ref.root_pos - [0.0, 0.0, 0.1])
    assert track(sunk).stats().mean_force_bw > 0.5


def test_assist_wrench_never_exceeds_its_bounds() -> None:
    cfg = TrackerConfig()
    rng = np.random.default_rng(0)
    args = [rng.normal(scale=s, size=(1000, n)) for s, n in ((1e4, 6), (10, 3), (10, 3), (10, 3), (100, 3))]
    force, torque = assist_wrench(*args, cfg=cfg, weight=300.0)
    assert np.linalg.norm(force, axis=-1).max() <= cfg.max_force_bw * 300.0 * (1 + 1e-9)
    assert np.linalg.norm(torque, axis=-1).max() <= cfg.max_torque * (1 + 1e-9)
    small = [a * 1e-6 for a in args]
    np.testing.assert_allclose(
        assist_wrench(*small, cfg=cfg, weight=300.0)[0],
        small[0][:, :3] + cfg.kp_pos * small[1] + cfg.kd_pos * small[2],
    )


def test_tight_bound_holds_in_the_simulation() -> None:
    cfg = TrackerConfig(max_force_bw=0.5, max_torque=20.0)
    result = track(floating(1.0), cfg)
    assert result.peak_step_force <= 0.5 * result.body_weight * (1 + 1e-9)
    assert result.peak_step_torque <= 20.0 * (1 + 1e-9)
    assert result.assist_force_bw.max() <= 0.5 + 1e-9
    assert result.stats().mean_body_err > 0.1  # half its weight unsupported: it falls away


def test_too_short_reference_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 2 frames"):
        track(home(1 / 30))


def _refs(root: Path) -> Path:
    src = root / "refs"
    write_native(src / "home.npz", home(0.5), provenance=PROVENANCE)
    write_native(src / "sub" / "float.npz", floating(0.5), provenance=PROVENANCE)
    return src


def test_track_dataset_writes_outputs_and_resumes(tmp_path: Path) -> None:
    src, out = _refs(tmp_path), tmp_path / "out"
    first = track_dataset(src, out)
    assert sorted(r["id"] for r in first.records) == ["home", "sub__float"] and not first.failed
    motion, provenance = read_native(out / "home.npz")
    assert motion.num_frames == 15 and provenance["tracked_from"].endswith("home.npz")
    lines = [json.loads(x) for x in (out / "index.jsonl").read_text().splitlines()]
    assert {x["id"] for x in lines} == {"home", "sub__float"} and all("mean_force_bw" in x for x in lines)
    again = track_dataset(src, out)
    assert again.skipped == 2 and not again.records
    (out / "home.npz").unlink()
    third = track_dataset(src, out)
    assert [r["id"] for r in third.records] == ["home"] and third.skipped == 1


def test_bad_file_fails_alone_with_its_name(tmp_path: Path) -> None:
    src = _refs(tmp_path)
    (src / "broken.npz").write_bytes(b"not an npz")
    summary = track_dataset(src, tmp_path / "out")
    assert len(summary.records) == 2
    [(path, reason)] = summary.failed
    assert path.name == "broken.npz" and "broken.npz" in reason


def test_cli_tracks_and_curates(tmp_path: Path) -> None:
    src, out = _refs(tmp_path), tmp_path / "out"
    res = CliRunner().invoke(app, ["track", str(src), str(out), "--curate"])
    assert res.exit_code == 0, res.output
    assert "curated: 1 kept, 1 dropped" in res.output and "dropped sub__float" in res.output
    kept = [json.loads(x)["id"] for x in (out / "curated.jsonl").read_text().splitlines()]
    assert kept == ["home"]


def test_teacher_output_of_a_real_clip(motions_dir: Path) -> None:
    from ikmr_cli.human.resample import resample
    from ikmr_cli.io.readers import read_motion
    from ikmr_cli.teacher import retarget_ik

    human = resample(read_motion(motions_dir / "amass_like" / "cmu_02_05_poses.npz"), 30.0)
    human = replace(human, root_pos=human.root_pos[:45], quats=human.quats[:45])
    result = track(retarget_ik(human))
    stats = result.stats()
    assert np.isfinite(result.motion.dof_pos).all()
    assert stats.mean_joint_err < 0.15 and stats.mean_body_err < 0.15
    assert 0.0 < stats.mean_force_bw < 1.5
