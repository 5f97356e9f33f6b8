"""``human/canonical.py``: mirror tables, bone lengths, canonical offsets and the pelvis frame."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, HumanMotion
from ikmr_cli.human.skeleton import rest_offsets

MIDLINE = ("pelvis", "spine1", "spine2", "spine3", "neck", "head")


def test_mirror_swaps_left_and_right_and_is_an_involution():
    m = canonical.MIRROR
    assert sorted(m) == list(range(NUM_JOINTS))
    np.testing.assert_array_equal(m[m], np.arange(NUM_JOINTS))
    for j, name in enumerate(SMPL_JOINTS):
        other = SMPL_JOINTS[m[j]]
        if name.startswith("left_"):
            assert other == "right_" + name[5:]
        elif name.startswith("right_"):
            assert other == "left_" + name[6:]
        else:
            assert name in MIDLINE and other == name
    assert sum(m[j] == j for j in range(NUM_JOINTS)) == len(MIDLINE)  # 6 on the midline, 8 pairs


def test_mirror_positions_and_offsets_twice_are_the_identity():
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(5, NUM_JOINTS, 3))
    once = canonical.mirror_positions(pos)
    np.testing.assert_array_equal(once[:, 1], pos[:, 2] * [1.0, -1.0, 1.0])  # left_hip <- reflected right_hip
    np.testing.assert_array_equal(canonical.mirror_positions(once), pos)
    off = rest_offsets("neutral")
    np.testing.assert_array_equal(canonical.mirror_offsets(canonical.mirror_offsets(off)), off)
    np.testing.assert_allclose(canonical.bone_lengths(canonical.mirror_offsets(off)),
                               canonical.bone_lengths(off)[canonical.MIRROR], rtol=1e-12)


def test_bone_and_leg_lengths_of_the_mean_skeleton():
    off = rest_offsets("neutral")
    lengths = canonical.bone_lengths(off)
    assert lengths.shape == (NUM_JOINTS,) and lengths[0] == 0.0
    # measured: shortest bone spine3 0.059 m, thighs 0.377/0.385 m, shanks 0.401/0.401 m
    assert np.all(lengths[1:] > 0.05) and np.all(lengths[1:] < 0.45)
    # left and right bones agree within 1 cm (measured: at most 7.8 mm, the thighs)
    assert np.abs(lengths - lengths[canonical.MIRROR]).max() < 0.01
    leg = canonical.leg_length(off)  # measured 0.8955 m
    assert 0.7 < leg < 1.0
    assert canonical.leg_length(0.01 * off) == pytest.approx(0.01 * leg, rel=1e-12)  # linear in the unit
    assert canonical.leg_length(canonical.mirror_offsets(off)) == pytest.approx(leg, rel=1e-12)


def test_canonical_offsets_keep_lengths_and_depend_on_lengths_only():
    mean = rest_offsets("neutral")
    np.testing.assert_allclose(canonical.canonical_offsets(mean), mean, atol=1e-6)  # the mean skeleton is its own
    source = rest_offsets("female", np.array([1.5, -0.5])) * 1.1
    canon = canonical.canonical_offsets(source)
    assert canon.shape == (NUM_JOINTS, 3) and canon.dtype == np.float32
    np.testing.assert_allclose(canonical.bone_lengths(canon), canonical.bone_lengths(source), atol=1e-6)
    # every bone along the mean SMPL direction (cosine 1)
    cos = np.sum(canon[1:] * mean[1:], -1) / np.linalg.norm(canon[1:], axis=-1) / np.linalg.norm(mean[1:], axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-6)
    # rotating each offset by its own random rotation (another rest pose / bone axis) changes nothing
    turned = Rotation.random(NUM_JOINTS, random_state=1).apply(source)
    np.testing.assert_allclose(canonical.canonical_offsets(turned), canon, atol=1e-6)


@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_pelvis_frame_is_the_amass_root_orientation(scale):
    """Hips and spine1 hang rigidly on the pelvis, so the pelvis frame built from their positions is
    the root rotation quats[:, 0], whatever the other joints do (any size of the mean body), up to one
    constant small turn: the rest frame is that of the left-right symmetrised mean
    skeleton (measured 1.1 deg from the mean skeleton's own)."""
    t = 40
    rng = np.random.default_rng(2)
    quats = Rotation.random(t * NUM_JOINTS, random_state=3).as_quat(scalar_first=True).reshape(t, NUM_JOINTS, 4)
    motion = HumanMotion(fps=30.0, root_pos=rng.normal(size=(t, 3)), quats=quats,
                         offsets=scale * rest_offsets("neutral"))
    frame = canonical.pelvis_frame(canonical.joint_positions(motion))
    root = Rotation.from_quat(quats[:, 0], scalar_first=True).as_matrix()
    assert frame.shape == (t, 3, 3)
    offset = Rotation.from_matrix(root.transpose(0, 2, 1) @ frame)
    assert offset.magnitude().max() < np.radians(1.5)
    np.testing.assert_allclose(offset.as_rotvec(), np.broadcast_to(offset.as_rotvec()[0], (t, 3)), atol=1e-9)
    np.testing.assert_allclose(frame @ frame.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (t, 3, 3)), atol=1e-9)
