"""Keypoint scaling: segment ratios from the two rest skeletons, root by leg length, sides kept."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.robot.g1 import load_mj_model
from ikmr_cli.teacher.scaling import (
    KEY_JOINTS,
    KEY_NAMES,
    KEY_PARENTS,
    compute_scaling,
    floor_line,
    floor_lines,
    g1_rest_positions,
    human_rest_positions,
    scale_positions,
    source_floor,
)


@pytest.fixture(scope="module")
def model():
    return load_mj_model()


def test_scaled_rest_segments_have_g1_lengths(model):
    offsets = rest_offsets()
    scaling = compute_scaling(offsets, model)
    human = human_rest_positions(offsets)[KEY_JOINTS][None]
    scaled = scale_positions(human, human[:, 0], scaling)[0]
    robot = g1_rest_positions(model)
    child = np.arange(1, len(KEY_NAMES))
    seg_scaled = np.linalg.norm(scaled[child] - scaled[KEY_PARENTS[child]], axis=-1)
    seg_robot = np.linalg.norm(robot[child] - robot[KEY_PARENTS[child]], axis=-1)
    np.testing.assert_allclose(seg_scaled, seg_robot, atol=1e-9)


def test_leg_ratio_scales_the_root_and_follows_the_skeleton(model):
    small = compute_scaling(rest_offsets() * 0.9, model)
    base = compute_scaling(rest_offsets(), model)
    assert 0.8 < base.leg_ratio < 0.95  # a 1.3 m robot from a 1.7 m mean human
    assert small.leg_ratio == pytest.approx(base.leg_ratio / 0.9)
    human = human_rest_positions(rest_offsets())[KEY_JOINTS][None]
    root = np.array([[1.0, -2.0, 0.9]])
    scaled = scale_positions(human + root[:, None], root, base)
    np.testing.assert_allclose(scaled[0, 0], root[0] * base.leg_ratio)


def test_rest_pose_faces_x_with_left_at_plus_y(model):
    human = human_rest_positions(rest_offsets())
    pos = dict(zip(KEY_NAMES, human[KEY_JOINTS], strict=True))
    for part in ("hip", "shoulder", "wrist", "ankle"):
        assert pos[f"left_{part}"][1] > 0.05 > -0.05 > pos[f"right_{part}"][1]
    assert pos["torso"][2] > 0.2  # up is +z
    robot = dict(zip(KEY_NAMES, g1_rest_positions(model), strict=True))
    assert robot["left_ankle"][1] > 0 > robot["right_ankle"][1]


def test_source_floor_follows_a_drifting_floor_and_ignores_climbing():
    fps, frames = 30.0, 300
    t = np.arange(frames)
    pos = np.zeros((frames, len(KEY_NAMES), 3))
    floor = 0.08 + 0.05 * t / frames  # the standing ankle drifts 5 cm up over 10 s
    swing = 0.1 * (np.sin(t / 3.0) > 0)  # one foot always planted, the other lifted half the time
    left, right = KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")
    pos[:, left, 2] = floor
    pos[:, right, 2] = floor + swing
    pos[150:180, [left, right], 2] += 0.5  # standing on a 0.5 m box for one second
    np.testing.assert_allclose(source_floor(pos, fps), floor, atol=0.005)


def test_floor_lines_fits_each_track_as_alone():
    fps, frames = 30.0, 317  # the last window is short
    t = np.arange(frames)
    rng = np.random.default_rng(3)
    drifting = 0.08 + 0.05 * t / frames + 0.1 * (np.sin(t / 3.0) > 0) * rng.random(frames)
    flat = np.full(frames, 0.02)
    flat[::30] = 0.0  # every window has the same lowest point: a level line
    jumping = 0.05 + np.abs(np.sin(t / 20.0))
    jumping[:60] = -0.5  # only two windows on the floor: no slope is fitted, the floor is the lowest point
    tracks = np.stack([drifting, flat, jumping], axis=1)
    lines = floor_lines(tracks, fps, band=0.1)
    assert lines.shape == tracks.shape
    for m in range(tracks.shape[1]):
        assert np.array_equal(lines[:, m], floor_line(np.ascontiguousarray(tracks[:, m]), fps, band=0.1))
    np.testing.assert_allclose(lines[:, 0], 0.08 + 0.05 * t / frames, atol=0.01)
    np.testing.assert_allclose(lines[:, 1], 0.0, atol=1e-12)
    assert np.all(lines[:, 2] == -0.5)


def test_scale_positions_is_the_chain_of_whole_array_steps(model):
    """The compiled chain: each keypoint its parent plus the scaled segment, rounded as numpy's
    whole-array steps round them, the root raised by a per-frame shift."""
    rng = np.random.default_rng(4)
    human, root, shift = rng.normal(size=(40, len(KEY_NAMES), 3)), rng.normal(size=(40, 3)), rng.normal(size=40)
    scaling = compute_scaling(rest_offsets(), model)
    want = np.empty_like(human)
    want[:, 0] = root * scaling.leg_ratio
    want[:, 0, 2] += shift
    for k in range(1, len(KEY_NAMES)):
        p = KEY_PARENTS[k]
        want[:, k] = want[:, p] + scaling.segment_ratio[k] * (human[:, k] - human[:, p])
    assert np.array_equal(scale_positions(human, root, scaling, shift), want)


def test_window_minima_are_argmins_pick():
    """Each window's minimum and its frame as ``argmin`` picks them: the first lowest, the first NaN,
    the last window short, infinities kept."""
    from ikmr_cli.teacher.scaling import _window_minima

    rng = np.random.default_rng(6)
    lower = rng.integers(0, 4, size=(97, 3)).astype(np.float64)  # ties
    lower[5, 0], lower[9, 0], lower[40:60, 1], lower[90, 2] = np.nan, np.nan, np.inf, -np.inf
    window, count = 10, 10
    rows = np.full((count * window, 3), np.inf)
    rows[:97] = lower
    rows = rows.reshape(count, window, 3)
    at = rows.argmin(axis=1)
    want = rows[np.arange(count)[:, None], at, np.arange(3)].T
    minima, frames = _window_minima(lower, window)
    np.testing.assert_array_equal(minima, want)
    np.testing.assert_array_equal(frames, (at + np.arange(count)[:, None] * window).T)
