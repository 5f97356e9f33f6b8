"""Resampling: exact on constant-rate motion, frame counts, shortest-arc slerp, a real clip."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import NUM_JOINTS, HumanMotion
from ikmr_cli.human.resample import resample
from ikmr_cli.human.skeleton import rest_offsets


def _spinning(frames: int, fps: float, rate: np.ndarray) -> HumanMotion:
    """Every joint turns at its own constant angular velocity ``rate`` (22, 3) rad/s; the root
    moves at 1.5 m/s along x."""
    t = np.arange(frames) / fps
    rotvec = t[:, None, None] * rate[None]
    quats = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat(scalar_first=True).reshape(frames, NUM_JOINTS, 4)
    root = np.stack([1.5 * t, np.zeros_like(t), np.full_like(t, 0.9)], axis=1)
    return HumanMotion(fps=fps, root_pos=root, quats=quats, offsets=rest_offsets(), source="synthetic")


def test_constant_rate_motion_is_exact():
    rate = np.random.default_rng(0).normal(scale=2.0, size=(NUM_JOINTS, 3))
    src = _spinning(121, 120.0, rate)
    out = resample(src, 50.0)
    want = _spinning(51, 50.0, rate)
    assert out.fps == 50.0 and out.num_frames == 51
    np.testing.assert_allclose(out.root_pos, want.root_pos, atol=1e-12)
    dots = np.abs(np.sum(out.quats * want.quats, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    assert out.offsets is src.offsets and out.source == "synthetic"


@pytest.mark.parametrize(("frames", "fps", "target", "want"), [
    (121, 120.0, 30.0, 31), (100, 60.0, 30.0, 50), (2, 30.0, 120.0, 5), (10, 30.0, 30.0, 10)])
def test_frame_counts_cover_the_source_span(frames, fps, target, want):
    out = resample(_spinning(frames, fps, np.zeros((NUM_JOINTS, 3))), target)
    assert out.num_frames == want
    assert (out.num_frames - 1) / target <= (frames - 1) / fps + 1e-9


def test_same_rate_keeps_the_frames():
    src = _spinning(40, 30.0, np.random.default_rng(1).normal(size=(NUM_JOINTS, 3)))
    out = resample(src, 30.0)
    np.testing.assert_allclose(out.root_pos, src.root_pos, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(out.quats * src.quats, axis=-1)), 1.0, atol=1e-9)


@pytest.mark.parametrize(("fps", "target"), [(120.0, 30.0), (120.0, 40.0), (60.0, 30.0)])
def test_whole_ratio_picks_the_frames_slerp_would_give(fps, target):
    src = _spinning(241, fps, np.random.default_rng(2).normal(size=(NUM_JOINTS, 3)))
    out = resample(src, target)
    step = int(fps / target)
    np.testing.assert_array_equal(out.quats, src.quats[::step])
    np.testing.assert_array_equal(out.root_pos, src.root_pos[::step])
    nudged = resample(src, target * (1 + 1e-7))  # off the source frames: the slerp path, same motion
    n = min(out.num_frames, nudged.num_frames)
    np.testing.assert_allclose(np.abs(np.sum(out.quats[:n] * nudged.quats[:n], axis=-1)), 1.0, atol=1e-6)


def test_slerp_takes_the_short_way_across_a_sign_flip():
    src = _spinning(3, 10.0, np.zeros((NUM_JOINTS, 3)))
    turn = Rotation.from_euler("z", [[0], [20], [40]], degrees=True).as_quat(scalar_first=True)
    src.quats[:, 5] = turn * np.array([1, -1, 1])[:, None]  # same rotations, flipped quaternion signs
    mid = resample(src, 20.0).quats[1, 5]
    angle = Rotation.from_quat(mid, scalar_first=True).magnitude()
    assert angle == pytest.approx(np.deg2rad(10.0), abs=1e-9)


def test_bad_target_fps():
    src = _spinning(5, 30.0, np.zeros((NUM_JOINTS, 3)))
    for fps in (0.0, -30.0, float("nan")):
        with pytest.raises(ValueError, match="fps"):
            resample(src, fps)
    with pytest.raises(ValueError, match="1 frame"):
        resample(_spinning(1, 30.0, np.zeros((NUM_JOINTS, 3))), 60.0)


def test_real_clip_down_to_30_fps(motions_dir):
    """120 fps mocap at 30 fps: the joint positions follow the source to well under a centimetre."""
    from ikmr_cli.io.amass import read_amass

    src = read_amass(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz")
    out = resample(src, 30.0)
    assert out.num_frames == int((src.num_frames - 1) / src.fps * 30.0) + 1
    pos_out, _ = human_fk(out.quats, out.root_pos, out.offsets)
    pos_src, _ = human_fk(src.quats, src.root_pos, src.offsets)
    times = np.arange(out.num_frames) / 30.0
    nearest = np.rint(times * src.fps).astype(int)  # source frames within 0.002 frames of the new times
    err = np.linalg.norm(pos_out - pos_src[nearest], axis=-1)
    assert err.max() < 0.005
