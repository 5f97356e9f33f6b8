"""The refinement's small compiled loops against the numpy and scipy operations they stand for, bit for bit."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.robot import kernels


def _steps(rng: np.random.Generator, n: int, joints: int = 5) -> np.ndarray:
    """Steps (n, 6 + joints) from tiny to large, some of them zero (scipy's small-angle series and its
    sin/cos branch both)."""
    step = rng.normal(size=(n, 6 + joints)) * rng.choice([0.0, 1e-5, 1e-3, 0.05, 1.0, 3.0], size=(n, 1))
    return step


def test_the_pose_update_is_scipys_rotation_and_numpys_clip_to_the_bit() -> None:
    rng = np.random.default_rng(0)
    n = 20000
    step = _steps(rng, n)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[: n // 4] = [1.0, 0.0, 0.0, 0.0]  # the identity, whose turned copies are often on the canonical edge
    root, dof = rng.normal(size=(n, 3)), rng.normal(size=(n, 5))
    lower, upper = np.full(5, -0.8), np.full(5, 0.9)
    want_quat = (Rotation.from_rotvec(step[:, 3:6]) * Rotation.from_quat(quat, scalar_first=True)).as_quat(
        canonical=True, scalar_first=True)
    want_root, want_dof = root + step[:, :3], np.clip(dof + step[:, 6:], lower, upper)
    kernels.advance(root, quat, dof, step, lower, upper)
    for got, want in ((root, want_root), (quat, want_quat), (dof, want_dof)):
        assert got.tobytes() == want.tobytes()


def test_clipped_rows_and_shifted_poses_are_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(1)
    step = rng.normal(size=(300, 7))
    reach = np.array([np.inf, 0.3, np.inf, 0.5, 1.0, 0.1, np.inf])
    want = np.clip(step, -reach, reach)
    kernels.clip_rows(step, -reach, reach)
    assert step.tobytes() == want.tobytes()
    root, pos, goal = rng.normal(size=(300, 3)), rng.normal(size=(300, 6, 3)), rng.normal(size=(300, 4, 3))
    share, shift = np.array([0.0, 0.5, 1.0, 1.0]), rng.normal(size=(300, 2)) * 0.05
    want = [x.copy() for x in (root, pos, goal)]
    want[0][:, :2] += shift
    want[1][..., :2] += shift[:, None]
    want[2][..., :2] += share[None, :, None] * shift[:, None]
    kernels.shift_pose(root, pos, goal, share, shift)
    for got, w in zip((root, pos, goal), want, strict=True):
        assert got.tobytes() == w.tobytes()


def test_the_support_of_a_pose_is_its_feet_and_each_clips_mean_centre_of_mass_height() -> None:
    rng = np.random.default_rng(2)
    lengths = np.array([7, 1, 12])
    n, bodies = int(lengths.sum()), 5
    pos, centres = rng.normal(size=(n, bodies, 3)), rng.normal(size=(n, bodies, 3))
    rot = Rotation.random(n * bodies, random_state=3).as_matrix().reshape(n, bodies, 3, 3)
    mass, feet = rng.uniform(0.5, 3.0, bodies), np.array([1, 3])
    foot_xy, yaw, height = kernels.support(pos, rot, centres, mass, feet, lengths)
    assert foot_xy.tobytes() == np.ascontiguousarray(pos[:, feet, :2]).tobytes()
    np.testing.assert_allclose(yaw, np.arctan2(rot[:, feet, 1, 0], rot[:, feet, 0, 0]), rtol=0, atol=1e-15)
    com = (centres[..., 2] * mass).sum(1) / mass.sum()
    clip = np.repeat(np.arange(len(lengths)), lengths)
    np.testing.assert_allclose(height, (np.bincount(clip, com) / lengths)[clip], rtol=1e-14)


def test_forward_kinematics_of_some_frames_are_those_rows_of_all_frames() -> None:
    """Frames in vector lanes: any subset and order of frames (a short last group too) gives each frame's
    bytes."""
    rng = np.random.default_rng(3)
    n, nb = 29, 6
    parent = np.array([-1, 0, 1, 1, 3, 4])
    dof_of = np.array([-1, 0, -1, 1, 2, 3])
    off_pos, off_quat, off_axis = rng.normal(size=(nb, 3)), rng.normal(size=(nb, 4)), rng.normal(size=(nb, 4))
    root, quat, dof = rng.normal(size=(n, 3)), rng.normal(size=(n, 4)), rng.normal(size=(n, 4))
    chain = (parent, dof_of, off_pos, off_quat, off_axis)
    pos, rot = kernels.forward(np.arange(n), root, quat, dof, *chain)
    for frames in (np.arange(n)[::-1], np.array([7]), np.arange(3, n, 4), rng.permutation(n)[:13]):
        some_pos, some_rot = kernels.forward(frames, root, quat, dof, *chain)
        assert some_pos[frames].tobytes() == pos[frames].tobytes()
        assert some_rot[frames].tobytes() == rot[frames].tobytes()
