"""Filters over time of clips laid end to end: they keep to each clip, and steady what would jump."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ikmr_cli.robot import temporal
from ikmr_cli.robot.refine import RefineConfig


def test_filters_never_mix_two_clips() -> None:
    """Two clips end to end, one still at 0 and one still at 1: each is its own after the low-pass and the
    neighbour steps (no step at the seam), and a correction jumping at the seam is not steadied."""
    x = np.r_[np.zeros(10), np.ones(10)][:, None]
    np.testing.assert_allclose(temporal.smooth_clips(x, [10, 10], 3.0), x)
    assert not temporal.neighbour_steps(x, [10, 10]).any()
    np.testing.assert_allclose(temporal.steady_joints(x, np.zeros_like(x), [10, 10], 0.3, 0.4), x)


@pytest.mark.parametrize("sigma", [0.7, 2.0, 90.0])
def test_the_low_pass_is_scipys_gaussian_of_each_clip_to_the_bit(sigma: float) -> None:
    """Clips of 1, 2, 5, 40 and 300 frames (some shorter than the kernel's radius), rows of any shape and
    float32 rows too: each clip comes out as scipy's ``gaussian_filter1d(mode="nearest")`` of it alone."""
    rng = np.random.default_rng(int(sigma * 10))
    lengths = [1, 2, 5, 40, 300]
    for shape, dtype in [((), np.float64), ((35,), np.float64), ((11, 3), np.float64), ((2,), np.float32)]:
        x = (rng.normal(size=(sum(lengths), *shape)) * 10.0 ** rng.uniform(-3, 2)).astype(dtype)
        got = temporal.smooth_clips(x, lengths, sigma)
        bounds = np.cumsum(lengths)[:-1]
        want = np.concatenate([gaussian_filter1d(c, sigma, axis=0, mode="nearest") for c in np.split(x, bounds)])
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


@pytest.mark.parametrize("stride", [2, 3])
def test_the_coarse_grid_is_each_clips_multiples_of_the_stride_and_its_last_frame(stride: int) -> None:
    """Clips of 1, 6, 7 and 8 frames: each clip's grid is its own (every ``stride``-th frame and its last),
    and each frame's neighbours on it and the way between are those of the clip alone."""
    lengths = [1, 6, 7, 8]
    grid = temporal.coarse_grid(lengths, stride)
    start = solved = 0
    for n in lengths:
        frames = np.unique(np.r_[np.arange(0, n, stride), n - 1])
        at = np.arange(n)
        hi = np.searchsorted(frames, at)
        lo = np.where(frames[hi] == at, hi, hi - 1)
        rows = slice(start, start + n)
        np.testing.assert_array_equal(grid.frames[solved:solved + len(frames)], start + frames)
        np.testing.assert_array_equal(grid.left[rows], solved + lo)
        np.testing.assert_array_equal(grid.right[rows], solved + hi)
        np.testing.assert_array_equal(grid.frac[rows, 0], (at - frames[lo]) / np.maximum(frames[hi] - frames[lo], 1))
        start, solved = start + n, solved + len(frames)
    assert len(grid.frames) == solved and len(grid.left) == start


def test_a_correction_that_would_make_a_joint_jump_is_steadied() -> None:
    """The network's joint steps 0.35 rad in one frame and the correction adds 0.2 rad there (under
    ``max_change_step``): the sum would step 0.55 rad, over the checker's 0.5. Low-passed around that frame,
    it steps no more than ``max_joint_step`` + 0.05; 10 frames away the correction is untouched."""
    net = np.zeros((40, 2))
    net[20:, 0] = 0.35
    change = np.zeros((40, 2))
    change[20:, 0] = 0.2
    change[:, 1] = 0.1  # a steady correction of a steady joint
    cfg = RefineConfig()
    out = temporal.steady_joints(change, net, [40], cfg.max_change_step, cfg.max_joint_step)
    assert np.abs(np.diff((net + change)[:, 0])).max() > 0.5
    assert np.abs(np.diff((net + out)[:, 0])).max() <= cfg.max_joint_step + 0.05
    np.testing.assert_allclose(out[[0, 9, 31, 39]], change[[0, 9, 31, 39]])
    np.testing.assert_allclose(out[:, 1], 0.1)


def test_a_root_correction_that_would_make_the_root_jump_is_steadied() -> None:
    """The network's root turns 0.45 rad about z in one frame and the correction adds 0.1 rad there: low-passed
    around that frame, the root turns less than the checker's 0.5 rad; a root that never turns fast is left
    exactly as refined."""
    yaw = np.where(np.arange(40) >= 20, 0.45, 0.0)
    net = Rotation.from_euler("z", yaw[:, None]).as_quat(scalar_first=True)
    refined = Rotation.from_euler("z", (yaw + np.where(np.arange(40) >= 20, 0.1, 0.0))[:, None]).as_quat(scalar_first=True)
    cap = RefineConfig().max_joint_step
    out = temporal.steady_turn(refined, net, [40], cap)
    turns = temporal.turns(out)
    assert temporal.turns(refined).max() > 0.5 > turns.max()
    np.testing.assert_allclose(out[[0, 39]], refined[[0, 39]], atol=1e-9)
    calm = Rotation.from_euler("z", np.linspace(0.0, 0.3, 40)[:, None]).as_quat(scalar_first=True)
    assert np.array_equal(temporal.steady_turn(calm, net, [40], cap), calm)


def test_a_root_steadied_in_one_clip_leaves_the_clip_beside_it_as_it_was() -> None:
    """Two clips end to end, the first turning too fast: only the first is steadied; the second comes back
    with the same bytes as when it is steadied alone (and as it went in)."""
    yaw = np.where(np.arange(40) >= 20, 0.45, 0.0)
    net = Rotation.from_euler("z", yaw[:, None]).as_quat(scalar_first=True)
    fast = Rotation.from_euler("z", (yaw + np.where(np.arange(40) >= 20, 0.1, 0.0))[:, None]).as_quat(scalar_first=True)
    calm = Rotation.from_euler("z", np.linspace(0.0, 0.3, 30)[:, None]).as_quat(scalar_first=True)
    cap = RefineConfig().max_joint_step
    both = temporal.steady_turn(np.r_[fast, calm], np.r_[net, calm], [40, 30], cap)
    assert temporal.turns(both[:40]).max() < 0.5
    assert both[40:].tobytes() == temporal.steady_turn(calm, calm, [30], cap).tobytes() == calm.tobytes()
