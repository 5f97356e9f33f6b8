"""The dynamics filter (physics/filter.py) and its runner (physics/filter_dataset.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.physics.filter import DynamicsFilter, FilterError
from ikmr_cli.physics.filter_dataset import INDEX, filter_paths
from ikmr_cli.robot.g1 import load_mj_model
from ikmr_cli.robot.motion import RobotMotion

PROVENANCE = {"source": "crafted", "ikmr_version": "test", "checkpoint_sha256": "-"}


@pytest.fixture(scope="module")
def flt() -> DynamicsFilter:
    return DynamicsFilter()


def standing(frames: int = 45, fps: float = 30.0) -> RobotMotion:
    q = load_mj_model().key("home").qpos
    return RobotMotion(
        fps, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)), "crafted"
    )


def test_a_standing_robot_stays_as_it_is(flt):
    ref = standing()
    out = flt.filter(ref)
    assert np.abs(out.motion.dof_pos - ref.dof_pos).max() < 1e-3
    assert np.abs(out.motion.root_pos - ref.root_pos).max() < 1e-3
    assert out.residual_bw.max() < 1e-3


def test_a_floating_reference_is_brought_down_onto_the_floor(flt):
    ref = standing(frames=60)
    ref.root_pos[:, 2] += 0.05  # hovering 5 cm up: 1 body weight of support from nowhere
    before = check_trajectory(ref)
    out = flt.filter(ref)
    after = check_trajectory(out.motion)
    assert before.series["residual_bw"].mean() > 0.9
    # It falls (a 5 cm drop takes ~0.1 s), lands and stands: soles on the floor, nothing below it.
    assert np.abs(after.series["sole_height"][-15:]).max() < 0.005
    assert after.series["floor_dist"].min() > -0.005
    assert after.series["residual_bw"][-15:].max() < 0.02
    assert out.motion.root_pos[-1, 2] == pytest.approx(ref.root_pos[0, 2] - 0.05, abs=0.005)


def test_a_teleporting_reference_is_lost_and_named(flt):
    ref = standing()
    ref.root_pos[20:, 0] += 1.0  # a 1 m jump between two frames: no floor can do that
    with pytest.raises(FilterError, match="lost the reference at frame 2"):
        flt.filter(ref)


@pytest.fixture(scope="module")
def teacher_punch(motions_dir) -> RobotMotion:
    from ikmr_cli.human.resample import resample
    from ikmr_cli.io.readers import read_motion
    from ikmr_cli.teacher import retarget_ik

    return retarget_ik(resample(read_motion(motions_dir / "amass_like" / "cmu_02_05_poses.npz"), 30.0))


def test_a_real_clip_becomes_feasible_and_stays_close(flt, teacher_punch):
    from ikmr_cli.physics.filter_dataset import filter_motion

    before = check_trajectory(teacher_punch).series["residual_bw"]
    result, figures = filter_motion(teacher_punch)
    after = check_trajectory(result.motion).series["residual_bw"]
    assert after.mean() < 0.5 * before.mean()
    assert (after > 0.05).mean() < 0.5 * (before > 0.05).mean()
    assert figures["deviation_cm_mean"] < 10.0


def test_filter_paths_writes_good_clips_names_lost_ones_and_resumes(tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    write_native(src / "stand.npz", standing(), provenance=PROVENANCE)
    lost = standing()
    lost.root_pos[20:, 0] += 1.0
    (src / "sub").mkdir()
    write_native(src / "sub" / "lost.npz", lost, provenance=PROVENANCE)
    np.savez(src / "sub" / "export.npz", joint_pos=np.zeros((3, 29)))  # another format: left alone
    out = tmp_path / "out"
    summary = filter_paths(src, out, progress=False)
    assert [(r["id"], r["file"]) for r in summary.records] == [("stand", "stand.npz")]
    assert len(summary.failed) == 1 and "lost.npz" in str(summary.failed[0][0])
    assert "frame 20" in summary.failed[0][1]
    assert not (out / "sub" / "lost.npz").exists()
    motion, provenance = read_native(out / "stand.npz")
    assert provenance["filtered_from"] == str(src / "stand.npz")
    assert (out / INDEX).exists()
    again = filter_paths(src, out, progress=False)
    assert again.skipped == 1 and not again.records and len(again.failed) == 1
