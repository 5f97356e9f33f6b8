"""Human forward kinematics: rest pose equals the facts, batching, dtypes, an independent reference."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from ikmr_cli.human import fk
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.human.skeleton import rest_offsets

IDENTITY = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_JOINTS, 1))


def _reference_fk(quats: np.ndarray, root: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One frame, joint by joint, with scipy rotations: the textbook recursion."""
    rots = [Rotation.from_quat(quats[0], scalar_first=True)]
    pos = [root]
    for j in range(1, NUM_JOINTS):
        p = SMPL_PARENTS[j]
        pos.append(pos[p] + rots[p].apply(offsets[j]))
        rots.append(rots[p] * Rotation.from_quat(quats[j], scalar_first=True))
    return np.stack(pos), np.stack([r.as_matrix() for r in rots])


@pytest.mark.parametrize("gender", ["neutral", "male", "female"])
def test_rest_pose_reproduces_the_facts(shared_dir, gender):
    facts = json.loads((shared_dir / "human" / "smpl_skeleton_facts.json").read_text())
    joints = np.asarray(facts[f"rest_joints_{gender}"][:NUM_JOINTS])
    pos, rot = human_fk(IDENTITY, np.zeros(3), rest_offsets(gender))
    np.testing.assert_allclose(pos, joints - joints[0], atol=1e-9)
    np.testing.assert_allclose(rot, np.broadcast_to(np.eye(3), (NUM_JOINTS, 3, 3)), atol=1e-12)


def test_random_poses_match_the_reference():
    rng = np.random.default_rng(0)
    quats = Rotation.random(5 * NUM_JOINTS, random_state=1).as_quat(scalar_first=True).reshape(5, NUM_JOINTS, 4)
    root = rng.normal(size=(5, 3))
    offsets = rest_offsets("male")
    pos, rot = human_fk(quats, root, offsets)
    for t in range(5):
        ref_pos, ref_rot = _reference_fk(quats[t], root[t], offsets)
        np.testing.assert_allclose(pos[t], ref_pos, atol=1e-12)
        np.testing.assert_allclose(rot[t], ref_rot, atol=1e-12)


def test_root_rotation_turns_the_whole_body():
    """A y-up to z-up root turn (as in AMASS) stands the rest skeleton upright in the world."""
    offsets = rest_offsets()
    quats = IDENTITY.copy()
    quats[0] = Rotation.from_euler("x", 90, degrees=True).as_quat(scalar_first=True)
    pos, _ = human_fk(quats, np.array([1.0, 2.0, 0.9]), offsets)
    head, pelvis = pos[SMPL_JOINTS.index("head")], pos[0]
    np.testing.assert_allclose(pelvis, [1.0, 2.0, 0.9])
    assert head[2] - pelvis[2] > 0.5 and abs(head[0] - pelvis[0]) < 0.05
    assert pos[SMPL_JOINTS.index("left_foot"), 2] < pelvis[2] - 0.8


def test_one_joint_moves_only_its_subtree():
    offsets = rest_offsets()
    knee, ankle, foot = (SMPL_JOINTS.index(n) for n in ("left_knee", "left_ankle", "left_foot"))
    quats = IDENTITY.copy()
    turn = Rotation.from_euler("x", 90, degrees=True)
    quats[knee] = turn.as_quat(scalar_first=True)
    rest, _ = human_fk(IDENTITY, np.zeros(3), offsets)
    bent, rot = human_fk(quats, np.zeros(3), offsets)
    moved = {ankle, foot}
    for j in range(NUM_JOINTS):
        if j not in moved:
            np.testing.assert_allclose(bent[j], rest[j], atol=1e-12)
    np.testing.assert_allclose(bent[ankle], rest[knee] + turn.apply(offsets[ankle]), atol=1e-12)
    np.testing.assert_allclose(rot[foot], turn.as_matrix(), atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_torch_batched_over_leading_dims(dtype):
    quats = torch.as_tensor(Rotation.random(2 * 3 * NUM_JOINTS, random_state=2).as_quat(scalar_first=True),
                            dtype=dtype).reshape(2, 3, NUM_JOINTS, 4)
    root = torch.randn(2, 3, 3, dtype=dtype)
    offsets = torch.as_tensor(rest_offsets(), dtype=dtype).expand(2, 3, NUM_JOINTS, 3)  # per-clip offsets
    pos, rot = human_fk(quats, root, offsets)
    assert isinstance(pos, torch.Tensor) and pos.dtype == dtype and pos.shape == (2, 3, NUM_JOINTS, 3)
    assert rot.shape == (2, 3, NUM_JOINTS, 3, 3)
    flat_pos, _ = human_fk(quats.reshape(6, NUM_JOINTS, 4).numpy(), root.reshape(6, 3).numpy(), rest_offsets())
    np.testing.assert_allclose(pos.reshape(6, NUM_JOINTS, 3).numpy(), flat_pos,
                               atol=1e-5 if dtype == torch.float32 else 1e-12)


def test_numpy_float32_stays_float32():
    pos, rot = human_fk(IDENTITY.astype(np.float32), np.zeros(3), rest_offsets())
    assert isinstance(pos, np.ndarray) and pos.dtype == np.float32 and rot.dtype == np.float32


def test_bad_shape():
    with pytest.raises(ValueError, match="22, 4"):
        human_fk(np.zeros((5, 21, 4)), np.zeros((5, 3)), rest_offsets())


def test_amass_clip_stands_on_the_ground(motions_dir):
    from ikmr_cli.io.amass import read_amass

    motion = read_amass(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz")
    pos, _ = human_fk(motion.quats, motion.root_pos, motion.offsets)
    head, pelvis = pos[:, SMPL_JOINTS.index("head")], pos[:, 0]
    toes = pos[:, [SMPL_JOINTS.index("left_foot"), SMPL_JOINTS.index("right_foot")], 2]
    assert np.all(head[:, 2] - pelvis[:, 2] > 0.4)  # z-up world, upright walk
    assert -0.05 < toes.min() < 0.1  # the toes were put near z = 0
    np.testing.assert_allclose(pelvis, motion.root_pos)


def test_joint_positions_are_the_chains_own_positions_to_the_bit() -> None:
    """``joint_positions`` (which skips the rotations of end joints) gives ``human_fk``'s positions bit for
    bit, on one skeleton and on a skeleton a frame, and these equal the chain summed term by term in
    index order from scipy's matrices."""
    rng = np.random.default_rng(5)
    quats, root = rng.normal(size=(4, 6, NUM_JOINTS, 4)), rng.normal(size=(4, 6, 3))
    for offsets in (rng.normal(size=(NUM_JOINTS, 3)), rng.normal(size=(4, 6, NUM_JOINTS, 3))):
        pos, rots = human_fk(quats, root, offsets)
        assert fk.joint_positions(quats, root, offsets).tobytes() == pos.tobytes()
    local = Rotation.from_quat(quats[1, 2], scalar_first=True).as_matrix()
    off = offsets[1, 2]
    want_pos, want_rot = [root[1, 2]], [local[0]]
    for j in range(1, NUM_JOINTS):
        g = want_rot[SMPL_PARENTS[j]]
        want_pos.append(want_pos[SMPL_PARENTS[j]] + g[:, 0] * off[j, 0] + g[:, 1] * off[j, 1] + g[:, 2] * off[j, 2])
        want_rot.append(g[:, :1] * local[j][0] + g[:, 1:2] * local[j][1] + g[:, 2:] * local[j][2])
    assert np.stack(want_pos).tobytes() == pos[1, 2].tobytes()
    assert np.stack(want_rot).tobytes() == rots[1, 2].tobytes()


def test_local_rotations_are_scipys_bit_for_bit():
    """The compiled local rotations: scipy's normalised quaternions' matrices, bit for bit (unit and
    unnormalised quaternions); a quaternion of no length is refused as scipy refuses it."""
    rng = np.random.default_rng(5)
    quats = np.concatenate([rng.normal(size=(500, 4)), Rotation.random(500, rng=rng).as_quat(scalar_first=True)])
    want = Rotation.from_quat(quats, scalar_first=True).as_matrix()
    assert np.array_equal(fk._local_matrices(quats), want)
    zero = np.tile(IDENTITY, (2, 1, 1))
    zero[1, 3] = 0.0
    with pytest.raises(ValueError, match="zero norm"):
        fk.joint_positions(zero, np.zeros((2, 3)), rest_offsets())
