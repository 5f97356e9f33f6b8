"""The refinement's last step: partly low-passed over time, kept as solved where a capsule pair
interpenetrates (on the joints that separate it) and on a standing foot's chain."""

from __future__ import annotations

import numpy as np

from ikmr_cli.robot import g1, refine
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses
from ikmr_cli.robot.refine_setup import LEG_COLUMNS, sharp_diagonal, sharp_share
from ikmr_cli.robot.temporal import kept_sharp, smooth_clips, spread_share

KIN = G1Kinematics()
NAMES = tuple(g1.KEY_BODIES)
J = {name: i for i, name in enumerate(g1.DOF_ORDER)}


def test_the_step_is_kept_where_needed_and_low_passed_elsewhere() -> None:
    rng = np.random.default_rng(0)
    lengths = [40, 30]
    step = rng.normal(size=(70, 5))
    near = np.zeros((70, 5), bool)
    near[[10, 11, 50], 1:3] = True
    keep = spread_share(near, lengths, 2.0)
    assert (keep[near] == 1.0).all() and keep[:, [0, 3, 4]].max() == 0.0
    assert 0.0 < keep[53, 1] < keep[51, 1] < 1.0 and keep[30, 1] < 1e-3  # around the lone frame 50
    out = kept_sharp(step, keep, lengths, 0.7)
    np.testing.assert_array_equal(out[near], step[near])
    low = smooth_clips(step, lengths, 0.7)
    np.testing.assert_array_equal(out[:, [0, 3, 4]], low[:, [0, 3, 4]])  # the variables no pair needs
    assert np.allclose(kept_sharp(step, keep, lengths, 0.0), step)
    # Clips are filtered each on its own: the second clip's result is that of the clip alone.
    alone = kept_sharp(step[40:], spread_share(near[40:], [30], 2.0), [30], 0.7)
    np.testing.assert_array_equal(out[40:], alone)


def test_a_standing_foot_keeps_its_legs_and_the_roots_step() -> None:
    cfg = refine.RefineConfig()
    stance = np.zeros((6, 2))
    stance[:3, 0] = 1.0
    keep = sharp_share(np.full((6, refine.NUM_VARS), -np.inf), stance, [6], cfg)
    left, right = LEG_COLUMNS
    assert (keep[:3, left] == 1.0).all() and (keep[:, right] == 0.0).all() and (keep[3:, left] == 0.0).all()
    assert (keep[:3, 3:6] == 1.0).all() and (keep[:3, :2] == cfg.sharp_stance_root).all() and (keep[:, 2] == 0).all()
    assert (keep[:, 6 + 15:] == 0.0).all()  # the arms


def _jittered_reach(frames: int) -> tuple[RobotMotion, np.ndarray]:
    """The home pose, its key targets with 2 cm of iid jitter, and the left hand folded into the hip on
    three frames in the middle."""
    q = g1.load_mj_model().key("home").qpos
    motion = RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)))
    keys = body_poses(motion, KIN)[0][:, [KIN.body_index(g1.KEY_BODIES[k]) for k in NAMES]]
    keys = keys + np.random.default_rng(1).normal(0.0, 0.02, keys.shape)
    mid = slice(frames // 2 - 1, frames // 2 + 2)
    motion.dof_pos[mid, J["left_shoulder_roll_joint"]] = -0.35
    motion.dof_pos[mid, J["left_elbow_joint"]] = 0.0
    return motion, keys


def test_the_last_step_is_smoother_but_still_pushes_a_short_collision_out() -> None:
    """Jittered targets: the joints' jerk is lower with the last step's update low-passed than with it
    sharp everywhere, and the hand that passes the hip for three frames is pushed as far out."""
    motion, keys = _jittered_reach(60)
    out = {}
    for sigma in (0.0, 0.7):
        cfg = refine.RefineConfig(sharp_smooth_frames=sigma, sole=0.0, goal_smooth=0.0, sharp_damping=0.0,
                                  sharp_leg_damping=0.0, axis_weights={})  # the low-pass alone
        out[sigma] = refine.refine([motion], [keys], [np.zeros((60, 2), bool)], NAMES, KIN, cfg)[0]
    jerk = {s: np.abs(np.diff(m.dof_pos, 3, axis=0)).mean() for s, m in out.items()}
    assert jerk[0.7] < 0.8 * jerk[0.0]
    mid = slice(29, 32)
    shoulder = {s: m.dof_pos[mid, J["left_shoulder_roll_joint"]] for s, m in out.items()}
    np.testing.assert_allclose(shoulder[0.7], shoulder[0.0], atol=0.02)


def test_the_last_steps_damping_steadies_the_joints_and_both_paths_agree() -> None:
    """Jittered targets: with ``sharp_damping`` the last step follows them frame by frame with less of the
    joints (jerk about three quarters of undamped here, the legs spared), the hand that passes the hip is
    still pushed out of it, and the compiled kernels (which take the damping folded into their prior)
    agree with the torch path."""
    motion, keys = _jittered_reach(60)
    out = {}
    for damping in (0.0, 0.15):  # undamped, and the default (the legs at ``sharp_leg_damping``)
        legs = {"sharp_leg_damping": 0.0} if damping == 0.0 else {}
        cfg = refine.RefineConfig(sharp_damping=damping, sole=0.0, goal_smooth=0.0, **legs)
        args = ([motion], [keys], [np.zeros((60, 2), bool)], NAMES, KIN, cfg)
        out[damping] = refine.refine(*args, compiled=True)[0]
        np.testing.assert_allclose(out[damping].dof_pos, refine.refine(*args, compiled=False)[0].dof_pos, atol=1e-4)
    jerk = {d: np.abs(np.diff(m.dof_pos, 3, axis=0)).mean() for d, m in out.items()}
    assert jerk[0.15] < 0.8 * jerk[0.0]  # 0.74: the legs, spared, carry most of this reach's jerk
    shoulder = out[0.15].dof_pos[29:32, J["left_shoulder_roll_joint"]]
    assert (shoulder > motion.dof_pos[29:32, J["left_shoulder_roll_joint"]] + 0.1).all()  # out from -0.35 rad


def test_the_last_steps_damping_spares_the_legs() -> None:
    """``sharp_diagonal``: nothing on the root, ``sharp_leg_damping`` on the hips, knees and ankles (they
    plant the standing feet and carry the balance), ``sharp_damping`` on every other joint."""
    cfg = refine.RefineConfig(sharp_damping=0.15, sharp_leg_damping=0.01)
    diag = sharp_diagonal(KIN, cfg)
    assert diag.shape == (6 + len(KIN.spec.joint_names),) and not diag[:6].any()
    for j, name in enumerate(KIN.spec.joint_names):
        leg = any(p in name for p in ("hip", "knee", "ankle"))
        assert diag[6 + j] == (0.01 if leg else 0.15), name
