"""position_fit on a real clip's joints: the skeleton steadying and the batched rotation solve."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.human.canonical import unit
from ikmr_cli.human.fk import human_fk
from ikmr_cli.io import position_fit as fit
from ikmr_cli.io.position_layouts import positions_array
from ikmr_cli.io.readers import read_motion


@pytest.fixture(scope="module")
def joints(motions_dir):
    """The world joints (T, 22, 3) of a real walk, from the project's forward kinematics."""
    clip = read_motion(motions_dir / "amass_like/cmu_02_01_walk_poses.npz", fps=20.0)
    return human_fk(clip.quats.astype(np.float64), clip.root_pos, clip.offsets)[0]


def test_positions_on_their_skeleton_are_left_as_they_are(joints):
    target = np.median(fit.edge_lengths(joints), axis=0)
    assert np.array_equal(fit.steady_lengths(joints, target), joints)


def test_length_noise_is_taken_out_where_it_is(joints):
    rng = np.random.default_rng(0)
    target = np.median(fit.edge_lengths(joints), axis=0)
    noisy = joints + rng.normal(0.0, 0.01, joints.shape)
    before = np.abs(fit.edge_lengths(noisy) - target)
    out = fit.steady_lengths(noisy, target)
    after = np.abs(fit.edge_lengths(out) - target)
    assert after.mean() < 0.1 * before.mean() and after.max() < 0.5 * before.max()
    assert np.linalg.norm(out - noisy, axis=-1).mean() < 0.01  # moved about as far as the noise, no further


def test_compiled_sweeps_are_the_whole_array_sweeps(joints):
    """The compiled sweeps against the sweeps written as whole-array numpy: every edge's move at once, a
    joint by ``_SHARE`` of them, until every edge is within the tolerance."""
    rng = np.random.default_rng(1)
    target = np.median(fit.edge_lengths(joints), axis=0)
    noisy = joints + rng.normal(0.0, 0.001, joints.shape)
    expected, sweeps = noisy.copy(), 0
    while sweeps < fit.PROJECTION_SWEEPS:
        d = expected[:, fit._EDGE_B] - expected[:, fit._EDGE_A]
        n = np.linalg.norm(d, axis=-1)
        if np.abs(n - target).max() < fit.STEADY_TOL_M:
            break
        expected += fit._SHARE @ (((n - target) / n)[..., None] * d)
        sweeps += 1
    assert 1 < sweeps < fit.PROJECTION_SWEEPS  # stopped by the tolerance after several sweeps
    assert np.abs(fit.steady_lengths(noisy, target) - expected).max() < 1e-12


def test_reading_at_another_rate_keeps_the_files_skeleton(tmp_path, motions_dir):
    clip = read_motion(motions_dir / "amass_like/cmu_02_01_walk_poses.npz", fps=20.0)
    np.save(tmp_path / "walk.npy", positions_array(clip, "smpl22").astype(np.float32))
    at_file, at_model = read_motion(tmp_path / "walk.npy"), read_motion(tmp_path / "walk.npy", fps=30.0)
    assert at_model.num_frames > at_file.num_frames
    assert np.allclose(at_model.offsets, at_file.offsets, atol=1e-12)


def test_batched_rotations_turn_each_rest_bone_onto_its_measured_one(joints):
    """Every joint with a child bone: its global rotation takes the rest bone's direction onto the
    measured one (the rotations read the joints of a pose of another skeleton: the mean SMPL rest's)."""
    rest = fit.rest_world()
    hands = joints[:, [20, 21]] + 0.08 * unit(joints[:, [20, 21]] - joints[:, [18, 19]])
    g = fit.global_rotations(joints, hands)
    assert np.allclose(np.swapaxes(g, -1, -2) @ g, np.eye(3), atol=1e-9) and np.allclose(np.linalg.det(g), 1.0)
    for j in range(1, 22):
        parent = int(fit.PARENTS[j])
        if parent in (0, 9):  # the pelvis and the chest turn onto their frame of several bones
            continue
        rest_bone = unit((rest[j] - rest[parent]) @ fit.R0)  # SMPL body frame
        turned = np.einsum("tij,j->ti", g[:, parent], rest_bone)
        measured = unit(joints[:, j] - joints[:, parent])
        assert np.degrees(np.arccos(np.clip((turned * measured).sum(-1), -1, 1))).max() < 0.05, j
