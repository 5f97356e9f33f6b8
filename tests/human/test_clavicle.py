"""``human/clavicle.py``: collar bones held within their cone, real captures left alone."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human import canonical
from ikmr_cli.human.clavicle import CONE_DEG, chest_frame, held_clavicles, rest_directions
from ikmr_cli.human.motion import SMPL_JOINTS
from ikmr_cli.human.skeleton import rest_joints
from ikmr_cli.io.readers import read_motion

J = {n: i for i, n in enumerate(SMPL_JOINTS)}
SIDES = (("left_collar", "left_shoulder"), ("right_collar", "right_shoulder"))


def _angles(pos: np.ndarray) -> np.ndarray:
    """Degrees (T, 2) between each collar bone and its rest direction, in the chest frame."""
    frame = chest_frame(pos)
    out = []
    for (c, s), rest in zip(SIDES, rest_directions(), strict=True):
        local = np.einsum("tij,ti->tj", frame, canonical.unit(pos[:, J[s]] - pos[:, J[c]]))
        out.append(np.degrees(np.arccos(np.clip(local @ rest, -1.0, 1.0))))
    return np.stack(out, axis=1)


def _rest_clip(frames: int = 5) -> np.ndarray:
    pos = rest_joints(np.array(canonical.mean_offsets()))
    return np.repeat(pos[None], frames, axis=0)


def test_rest_directions_are_mirror_images():
    left, right = rest_directions()
    np.testing.assert_allclose(right, left * np.array([1.0, -1.0, 1.0]), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rest_directions(), axis=1), 1.0)


def test_a_pose_inside_the_cone_is_returned_as_it_is():
    pos = _rest_clip()
    turned = pos @ Rotation.from_euler("xyz", [40, 75, -20], degrees=True).as_matrix().T + 3.0
    assert held_clavicles(turned) is turned  # the whole body turned: the chest frame turns with it


def test_a_shoulder_drawn_down_goes_back_onto_the_cone_and_nothing_else_moves():
    pos = _rest_clip()
    c, s = J["left_collar"], J["left_shoulder"]
    bone = pos[:, s] - pos[:, c]
    down = Rotation.from_euler("z", np.linspace(10, 120, len(pos))[:, None], degrees=True).apply(bone)
    pos[:, s] = pos[:, c] + down  # the collar bone swung down, 10 to 120 degrees
    held = held_clavicles(pos)
    angles = _angles(held)
    assert angles.max() <= CONE_DEG + 1e-6
    far = _angles(pos)[:, 0] > CONE_DEG
    assert far.any() and not far.all()
    np.testing.assert_allclose(angles[far, 0], CONE_DEG, atol=1e-6)  # onto the cone, not past it
    np.testing.assert_array_equal(held[~far], pos[~far])
    np.testing.assert_allclose(np.linalg.norm(held[:, s] - held[:, c], axis=-1), np.linalg.norm(bone, axis=-1))
    others = [j for j in range(len(SMPL_JOINTS)) if j != s]
    np.testing.assert_array_equal(held[:, others], pos[:, others])


def test_the_rule_commutes_with_the_mirror():
    pos = _rest_clip()
    for c, s, angle in (("left_collar", "left_shoulder", 70), ("right_collar", "right_shoulder", -95)):
        bone = pos[:, J[s]] - pos[:, J[c]]
        pos[:, J[s]] = pos[:, J[c]] + Rotation.from_euler("x", angle, degrees=True).apply(bone)
    np.testing.assert_allclose(held_clavicles(canonical.mirror_positions(pos)),
                               canonical.mirror_positions(held_clavicles(pos)), atol=1e-12)


def test_real_captures_are_left_alone_and_the_odd_fit_is_held(motions_dir):
    for path in (motions_dir / "cmu_bvh" / "cmu_131_03_start_hop_stop_mj.bvh",
                 motions_dir / "amass_like" / "cmu_05_06_dance_cartwheel_pirouette_jete_poses.npz",
                 motions_dir / "cmu_cc3_bvh" / "007_01.bvh"):
        pos = canonical.joint_positions(read_motion(path, fps=30.0))
        assert held_clavicles(pos) is pos, path.name
    odd = canonical.joint_positions(read_motion(motions_dir / "amass_like" / "cmu_131_03_start_hop_stop_mj_poses.npz",
                                                fps=30.0))
    assert _angles(odd).max() > 90.0  # the fit swings its collar bones far off
    assert _angles(held_clavicles(odd)).max() <= CONE_DEG + 1e-6


@pytest.mark.parametrize("frames", [0, 1])
def test_short_inputs(frames):
    pos = _rest_clip(frames)
    assert held_clavicles(pos).shape == pos.shape
