"""Balance: the ZMP of point masses, the way into the stance sole, and the shift that closes it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from pytorch_kinematics import transforms as tf
from scipy.linalg import block_diag, solveh_banded

from ikmr_cli.robot import balance, g1, kernels, refine
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses

KIN = G1Kinematics(dtype=torch.float64)
NAMES = tuple(g1.KEY_BODIES)
CFG = balance.BalanceConfig()


def _second_difference(lengths: list[int], dt: float) -> np.ndarray:
    """The definition: per clip of ``lengths`` end to end, the second difference (N, N), each clip's end
    rows copying their neighbours' (no acceleration invented at the ends), none in a clip under 3 frames."""
    blocks = []
    for m in lengths:
        d2 = np.zeros((m, m))
        for r in range(m if m >= 3 else 0):
            mid = min(max(r, 1), m - 2)
            d2[r, mid - 1:mid + 2] = [1.0, -2.0, 1.0]
        blocks.append(d2 / dt**2)
    return block_diag(*blocks)


def _home(frames: int = 30) -> RobotMotion:
    q = g1.load_mj_model().key("home").qpos
    return RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)))


def _pose(motion: RobotMotion) -> tuple[np.ndarray, np.ndarray]:
    """FK positions (T, B, 3) and rotation matrices (T, B, 3, 3)."""
    pos, quat = KIN.forward(*(KIN.tensor(x) for x in (motion.root_pos, motion.root_quat, motion.dof_pos)))
    return pos.numpy(), tf.quaternion_to_matrix(quat).numpy()


def _zmp(motion: RobotMotion) -> np.ndarray:
    return balance.zmp(balance.body_centres(*_pose(motion), KIN), g1.mass_properties(KIN.spec.xml)[0], motion.fps)


def test_the_zmp_of_a_still_pose_is_under_its_centre_of_mass() -> None:
    motion = _home()
    centres = balance.body_centres(*_pose(motion), KIN)
    mass = g1.mass_properties(KIN.spec.xml)[0]
    com = (centres * mass[:, None]).sum(1) / mass.sum()
    np.testing.assert_allclose(_zmp(motion), com[:, :2], atol=1e-9)


def test_accelerating_forward_moves_the_zmp_back_by_height_over_g() -> None:
    """A rigid body accelerating at a: the ZMP trails the CoM by h a / g (the cart-table model, exactly)."""
    still = _home()
    t = np.arange(still.num_frames) / still.fps
    moving = RobotMotion(still.fps, still.root_pos + np.c_[0.5 * 2.0 * t**2, 0 * t, 0 * t], still.root_quat,
                         still.dof_pos)
    centres = balance.body_centres(*_pose(moving), KIN)
    mass = g1.mass_properties(KIN.spec.xml)[0]
    com = (centres * mass[:, None]).sum(1) / mass.sum()
    np.testing.assert_allclose(_zmp(moving)[:, 0], com[:, 0] - com[:, 2] * 2.0 / balance.GRAVITY, atol=1e-6)


def test_the_way_into_the_sole_is_zero_inside_and_points_in_from_outside() -> None:
    foot = np.zeros((2, 2, 2))
    foot[:, 1] = [0.0, -0.2]
    yaw = np.zeros((2, 2))
    stance = np.array([[True, False], [True, True]])
    p = np.array([[0.05, 0.06], [0.05, 0.06]])  # 6 cm beside the left sole's centre line
    way, supported = balance.zmp_error(p, foot, yaw, stance, CFG)
    assert supported.tolist() == [True, True]
    np.testing.assert_allclose(way[0], [0.0, CFG.box_y[1] - 0.06])
    np.testing.assert_allclose(way[1], [0.0, CFG.box_y[1] - 0.06])  # outside both feet too
    rotated, _ = balance.zmp_error(np.array([[-0.06, 0.05]]), foot[:1], np.full((1, 2), np.pi / 2), stance[:1], CFG)
    np.testing.assert_allclose(rotated[0], [0.06 - CFG.box_y[1], 0.0], atol=1e-12)


def test_in_double_support_the_zmp_may_lie_anywhere_between_the_feet() -> None:
    """Feet 20 cm apart, turned 90 degrees: a ZMP between them needs nothing, one ahead of both toes is
    brought back; with ``double=0`` double support is left alone."""
    foot = np.array([[[0.1, 0.0], [-0.1, 0.0]]] * 2)  # side by side along x, facing +y
    yaw = np.full((2, 2), np.pi / 2)
    stance = np.ones((2, 2), bool)
    p = np.array([[0.0, 0.05], [0.0, 0.2]])
    way, supported = balance.zmp_error(p, foot, yaw, stance, CFG)
    assert supported.all()
    np.testing.assert_allclose(way[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(way[1], [0.0, CFG.box_x[1] - 0.2], atol=1e-12)
    alone, supported = balance.zmp_error(p, foot, yaw, stance, replace(CFG, double=0.0))
    assert not supported.any() and not alone.any()


def test_the_shift_moves_the_zmp_by_what_was_asked_and_is_smooth() -> None:
    n, fps = 90, 30.0
    error = np.zeros((n, 2))
    error[30:60, 1] = 0.05
    single = np.zeros(n, bool)
    single[30:60] = True
    shift = balance.balance_shift(error, single, 0.7, fps, CFG)
    d2 = _second_difference([n], 1.0 / fps)
    moved = shift[:, 1] - 0.7 / balance.GRAVITY * (d2 @ shift[:, 1])
    assert abs(moved[30:60].mean() - 0.05) < 0.01
    assert np.abs(np.diff(shift[:, 1])).max() < 0.01  # under 1 cm a frame
    assert not balance.balance_shift(error, np.zeros(n, bool), 0.7, fps, CFG).any()


def test_refine_on_one_foot_brings_the_zmp_over_that_foot() -> None:
    """Home pose, left foot planted, right foot in swing: its ZMP lies between the feet (about 12 cm
    beside the left sole's box); after the refinement with balance it is within 2 cm of it."""
    motion = _home()
    keys = body_poses(motion, KIN)[0][:, [KIN.body_index(g1.KEY_BODIES[k]) for k in NAMES]]
    stance = np.zeros((motion.num_frames, 2), bool)
    stance[:, 0] = True

    def outside(m: RobotMotion) -> float:
        pos, rot = _pose(m)
        feet = [KIN.body_index(b) for b in g1.FOOT_BODIES.values()]
        yaw = np.arctan2(rot[:, feet, 1, 0], rot[:, feet, 0, 0])
        way, _ = balance.zmp_error(_zmp(m), pos[:, feet, :2], yaw, stance, CFG)
        return float(np.linalg.norm(way, axis=1)[5:-5].mean())

    assert outside(motion) > 0.08
    cfg = refine.RefineConfig(swing=0.0)
    out = refine.refine([motion], [keys], [stance], NAMES, KIN, cfg)[0]
    assert outside(out) < 0.02
    off = refine.refine([motion], [keys], [stance], NAMES, KIN, refine.RefineConfig(swing=0.0, balance=None))[0]
    assert outside(off) > 0.08


def test_clips_solved_together_get_each_their_own_shift() -> None:
    """Three clips (one too short to have accelerations) in one solve: the shifts of each on its own."""
    rng = np.random.default_rng(0)
    lengths, heights = [40, 2, 60], [0.6, 0.7, 0.65]
    n = sum(lengths)
    error, single = rng.normal(0.0, 0.02, (n, 2)), rng.random(n) > 0.5
    joint = balance.balance_shift(error, single, np.repeat(heights, lengths), 30.0, CFG, lengths)
    starts = np.r_[0, np.cumsum(lengths)[:-1]]
    alone = [balance.balance_shift(error[a:a + m], single[a:a + m], h, 30.0, CFG)
             for a, m, h in zip(starts, lengths, heights, strict=True)]
    np.testing.assert_allclose(joint, np.concatenate(alone), atol=1e-12)


def test_each_clips_band_solve_is_lapacks_to_the_bit() -> None:
    """The compiled banded Cholesky gives scipy's ``solveh_banded`` (LAPACK's pbsv) of each clip's own
    system to the last bit (clips of 1 and of 3 frames or more; scipy solves a 2-frame band as tridiagonal),
    and zero on a clip without support."""
    rng = np.random.default_rng(1)
    lengths = np.array([1, 3, 40, 200, 17], dtype=np.int64)
    n = int(lengths.sum())
    weight = rng.random(n) + 0.1
    weight[44:244] = 0.0  # the fourth clip has no support
    bands = np.zeros((3, n))
    bands[0] = rng.uniform(3.0, 6.0, n)
    bands[1, :-1], bands[2, :-2] = rng.uniform(-1.2, 0.0, n - 1), rng.uniform(0.0, 0.4, n - 2)
    rhs = rng.normal(size=(n, 2))
    got = balance._solve_clips(bands, rhs, weight, lengths)
    for a, m in zip(np.r_[0, np.cumsum(lengths)[:-1]], lengths, strict=True):
        want = solveh_banded(bands[:min(3, m), a:a + m], rhs[a:a + m], lower=True) if (weight[a:a + m] > 0).any() else np.zeros((m, 2))
        assert got[a:a + m].tobytes() == want.tobytes()


def test_the_banded_normal_equations_are_those_of_the_definition() -> None:
    """``kernels.balance_bands`` against A^T W A + smooth D1^T D1 + size I and A^T W e formed densely, A = 1 -
    (height / g) d^2/dt^2, over clips of 40, 2, 1, 3 and 60 frames (no row across a clip's ends)."""
    rng = np.random.default_rng(2)
    lengths, fps = [40, 2, 1, 3, 60], 30.0
    n = sum(lengths)
    error, weight = rng.normal(0.0, 0.02, (n, 2)), np.where(rng.random(n) > 0.5, rng.uniform(0.5, 1.0, n), 0.0)
    height = rng.uniform(0.5, 0.8, n)
    a = np.eye(n) - height[:, None] / balance.GRAVITY * _second_difference(lengths, 1.0 / fps)
    w = np.diag(np.where(weight > 0, weight, CFG.hold))
    d1 = (np.eye(n, k=1) - np.eye(n))[:-1] * fps
    d1 = d1[np.setdiff1d(np.arange(n - 1), np.cumsum(lengths)[:-1] - 1)]  # no velocity across a clip's end
    lhs = a.T @ w @ a + CFG.smooth * d1.T @ d1 + CFG.size * np.eye(n)
    bands, rhs = kernels.balance_bands(error, weight, height, np.array(lengths), fps, balance.GRAVITY, CFG.hold,
                                       CFG.smooth, CFG.size)
    for k in range(3):
        np.testing.assert_allclose(bands[k, :n - k], np.diagonal(lhs, -k), rtol=1e-12, atol=1e-9)
    assert not np.tril(lhs, -3).any()  # nothing beyond the bands
    np.testing.assert_allclose(rhs, a.T @ w @ error, rtol=1e-12, atol=1e-12)


def test_the_zmp_of_clips_end_to_end_is_that_of_the_second_difference() -> None:
    """The compiled ZMP against its definition: accelerations by ``_second_difference`` (clips of 40, 2, 1,
    3 and 60 frames, the short ones without accelerations)."""
    rng = np.random.default_rng(0)
    lengths = [40, 2, 1, 3, 60]
    centres = rng.normal(size=(sum(lengths), 30, 3)) + [0.0, 0.0, 1.0]
    mass = rng.uniform(0.5, 3.0, 30)
    n = len(centres)
    acc = (_second_difference(lengths, 1 / 30) @ centres.reshape(n, -1)).reshape(centres.shape)
    lift = mass * (balance.GRAVITY + acc[..., 2])
    num = (lift[..., None] * centres[..., :2] - (mass * centres[..., 2])[..., None] * acc[..., :2]).sum(1)
    np.testing.assert_allclose(balance.zmp(centres, mass, 30.0, lengths), num / lift.sum(1, keepdims=True),
                               atol=1e-9)


def test_a_clips_shift_is_the_same_bytes_alone_and_beside_others() -> None:
    """Balance solves clip by clip: a clip's shift does not change in the last bit with its neighbours."""
    rng = np.random.default_rng(1)
    lengths = [50, 33, 70]
    n = sum(lengths)
    error, single = rng.normal(0.0, 0.02, (n, 2)), rng.random(n) > 0.4
    height = np.repeat([0.6, 0.7, 0.65], lengths)
    joint = balance.balance_shift(error, single, height, 30.0, CFG, lengths)
    alone = balance.balance_shift(error[50:83], single[50:83], height[50:83], 30.0, CFG)
    assert joint[50:83].tobytes() == alone.tobytes()
    dense = _second_difference([33], 1 / 30)
    a = np.eye(33) - 0.7 / balance.GRAVITY * dense
    w = np.diag(np.where(single[50:83], 1.0, CFG.hold))
    d1 = (np.eye(33, k=1) - np.eye(33))[:-1] * 30.0
    lhs = a.T @ w @ a + CFG.smooth * d1.T @ d1 + CFG.size * np.eye(33)
    np.testing.assert_allclose(alone, np.clip(np.linalg.solve(lhs, a.T @ w @ error[50:83]), -CFG.max_shift,
                                              CFG.max_shift), atol=1e-12)
