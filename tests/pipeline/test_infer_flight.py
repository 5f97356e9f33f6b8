"""The default path keeps a jump's flight: phases from the source, the refinement's goals rising with it,
the shipped checkpoint's output leaving the floor for the source's flight and a walk staying on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ikmr_cli import paths
from ikmr_cli.human import canonical
from ikmr_cli.io.position_layouts import positions_array
from ikmr_cli.io.readers import read_motion
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint
from ikmr_cli.pipeline.infer import PELVIS, levelled_goals, prepare_clip, retarget_clips
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.post import sole_heights, straight_height
from ikmr_cli.robot.refine import RefineConfig
from ikmr_cli.robot.temporal import smooth_clips
from ikmr_cli.teacher.scaling import KEY_JOINTS, KEY_NAMES, source_floor

KIN = G1Kinematics()
JUMP = "amass_like/cmu_131_08_poses.npz"  # held out: a standing jump, 0.6 s in the air
WALK = "amass_like/cmu_02_01_walk_poses.npz"


def _scaled_range(motion) -> float:
    """The human pelvis's height range above its floor line, times the leg ratio."""
    pos = canonical.joint_positions(motion)
    height = motion.root_pos[:, 2] - source_floor(pos[:, KEY_JOINTS], motion.fps)
    return float(np.ptp(height) * ft.root_scale(canonical.canonical_offsets(motion.offsets)))


@pytest.fixture(scope="module")
def jump(motions_dir: Path):
    return read_motion(motions_dir / JUMP, fps=ft.MODEL_FPS)


def test_a_flight_has_no_planted_foot_and_its_goals_rise(jump) -> None:
    clip = prepare_clip(jump)
    assert 12 <= clip.flight.sum() <= 22
    assert not clip.contacts[clip.flight].any() and not clip.planted[clip.flight].any()
    # the goals' pelvis follows the jump (a 0.2 s low-pass of the root kept 0.6x of it)
    assert np.ptp(clip.goals[:, 0, 2]) > 0.9 * _scaled_range(jump)
    # and the ankle goals leave the floor with it
    ankles = clip.goals[:, [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")], 2]
    assert ankles[clip.flight].min() > ankles.min() + 0.03 and ankles[clip.flight].max() > ankles.min() + 0.3


def test_the_shipped_checkpoint_jumps_and_walks(jump, motions_dir: Path) -> None:
    model, card = load_checkpoint(paths.DEFAULT_CHECKPOINT)
    walk = read_motion(motions_dir / WALK, fps=ft.MODEL_FPS)
    out_jump, out_walk = (r.motion for r in retarget_clips(model, card, [jump, walk], KIN))
    ratio = np.ptp(out_jump.root_pos[:, 2]) / _scaled_range(jump)
    assert 0.8 <= ratio <= 1.25
    soles = sole_heights(out_jump, KIN)
    flight = prepare_clip(jump).flight
    assert (soles > 0.02).sum() >= 0.7 * flight.sum()
    assert soles.min() > -1e-4
    # the free fall: the pelvis's acceleration inside the flight is -g
    z = out_jump.root_pos[:, 2]
    inside = np.flatnonzero(flight)[1:-1]
    acc = (z[inside + 1] - 2 * z[inside] + z[inside - 1]) * ft.MODEL_FPS ** 2
    np.testing.assert_allclose(acc, -9.81, atol=0.5)
    assert not (sole_heights(out_walk, KIN) > 0.02).any()


def test_the_legs_height_is_low_passed_only_on_jittery_keypoints(motions_dir: Path, tmp_path: Path) -> None:
    """A walk's pelvis height goal keeps its motion, read from the file or as clean joint positions; as
    joint positions with 2 cm of jitter (which the reader filters) it is low-passed over ``goal_smooth``
    frames as the other targets are, and the soles' fronts are held down only where the heel is."""
    walk = read_motion(motions_dir / WALK, fps=20.0)
    arr = positions_array(walk, "smpl22")
    np.save(tmp_path / "clean.npy", arr)
    np.save(tmp_path / "jitter.npy", arr + np.random.default_rng(0).normal(0.0, 0.02, arr.shape))
    cfg = RefineConfig()
    for name, jittery in (("clean.npy", False), ("jitter.npy", True)):
        clip = prepare_clip(read_motion(tmp_path / name, fps=ft.MODEL_FPS))
        assert clip.jittery is jittery
        assert clip.toes is (clip.planted if jittery else clip.contacts)
        body = np.zeros((clip.num_frames, len(KIN.body_names), 3))
        body[:, KIN.body_index("pelvis"), 2] = clip.goals[:, PELVIS, 2]  # the network at the goals' level
        height = levelled_goals(clip, body, ft.MODEL_FPS, KIN, cfg)[:, PELVIS, 2]
        want = smooth_clips(clip.goals[:, PELVIS, 2], [clip.num_frames], cfg.goal_smooth) if jittery \
            else clip.goals[:, PELVIS, 2]
        np.testing.assert_allclose(height, want, atol=1e-12)
    assert not prepare_clip(read_motion(motions_dir / WALK, fps=ft.MODEL_FPS)).jittery


def test_over_a_planted_heel_the_height_target_is_no_higher_than_straight_legs(jump) -> None:
    """A network 10 cm above the jump's goals lifts their level past what the G1's straight legs reach
    (0.79 m): where a heel is planted the target stops there; in the flight and where no heel is down
    it keeps the level."""
    clip = prepare_clip(jump)
    body = np.zeros((clip.num_frames, len(KIN.body_names), 3))
    raised = clip.goals[:, PELVIS, 2] + 0.1
    body[:, KIN.body_index("pelvis"), 2] = raised
    height = levelled_goals(clip, body, ft.MODEL_FPS, KIN, RefineConfig())[:, PELVIS, 2]
    top = straight_height(KIN)
    assert 0.78 < top < 0.80
    down = clip.planted.any(axis=1)
    assert (raised[down] > top).sum() > 10 and (~down).sum() > clip.flight.sum() > 10
    np.testing.assert_allclose(height[down], np.minimum(raised[down], top), atol=1e-9)
    np.testing.assert_allclose(height[~down], raised[~down], atol=1e-9)
