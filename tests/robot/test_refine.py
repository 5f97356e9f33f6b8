"""The batched refinement: its Jacobians, and each of its terms doing what it says on crafted poses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import g1, jacobians, refine, refine_setup
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses, ground_align, sole_heights

KIN = G1Kinematics()
KIN64 = G1Kinematics(dtype=torch.float64)
NAMES = tuple(g1.KEY_BODIES)
J = {name: i for i, name in enumerate(g1.DOF_ORDER)}
T = 20


def _home(frames: int = T) -> RobotMotion:
    q = g1.load_mj_model().key("home").qpos
    return RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), np.tile(q[7:], (frames, 1)))


def _key_positions(motion: RobotMotion) -> np.ndarray:
    return body_poses(motion, KIN64)[0][:, [KIN64.body_index(g1.KEY_BODIES[k]) for k in NAMES]]


def _structure_terms(kin: G1Kinematics, motion: RobotMotion):
    s = refine.structure(kin)
    root, quat, dof = (kin.tensor(x) for x in (motion.root_pos, motion.root_quat, motion.dof_pos))
    pos, bq = kin.forward(root, quat, dof)
    return s, root, pos, *jacobians.hinge_axes(pos, tf.quaternion_to_matrix(bq), s.joint_body, s.axis)



def test_key_bodies_move_onto_reachable_targets_within_the_limits() -> None:
    """Targets from a nearby pose (every joint 0.15 rad away, the root 3 cm): the key bodies close most
    of the gap in three steps, and no joint leaves its range."""
    motion = _home()
    rng = np.random.default_rng(1)
    other = replace(motion, root_pos=motion.root_pos + [0.03, -0.02, 0.0],
                    dof_pos=np.clip(motion.dof_pos + rng.normal(0, 0.15, motion.dof_pos.shape[1]),
                                    KIN.spec.lower, KIN.spec.upper))
    goal = _key_positions(other)
    weights = {k: 1.0 for k in NAMES}
    cfg = refine.RefineConfig(key_weights=weights, collision=0.0, sole=0.0)
    out = refine.refine([motion], [goal], [np.zeros((T, 2), bool)], NAMES, KIN, cfg)[0]
    before = np.linalg.norm(_key_positions(motion) - goal, axis=-1).mean()
    after = np.linalg.norm(_key_positions(out) - goal, axis=-1).mean()
    assert after < 0.3 * before
    assert (out.dof_pos >= KIN.spec.lower - 1e-6).all() and (out.dof_pos <= KIN.spec.upper + 1e-6).all()


def test_a_pose_on_its_own_targets_is_left_alone() -> None:
    """The home pose, its soles put exactly on the floor (the keyframe's are 0.5 mm under it, which the
    planted soles' rows would lift), on its own key positions: nothing to correct."""
    motion = ground_align(_home(), KIN64)
    out = refine.refine([motion], [_key_positions(motion)], [np.ones((T, 2), bool)], NAMES, KIN)[0]
    np.testing.assert_allclose(out.dof_pos, motion.dof_pos, atol=2e-3)
    np.testing.assert_allclose(out.root_pos, motion.root_pos, atol=1e-3)


def test_planted_soles_are_put_flat_on_the_floor() -> None:
    """The robot 3 cm in the air with its left ankle pitched: planted, both soles end on z = 0, flat."""
    motion = _home()
    motion.root_pos[:, 2] += 0.03
    motion.dof_pos[:, J["left_ankle_pitch_joint"]] += 0.15
    cfg = refine.RefineConfig(key_weights={}, collision=0.0)
    out = refine.refine([motion], [np.zeros((T, len(NAMES), 3))], [np.ones((T, 2), bool)], NAMES, KIN, cfg)[0]
    s, root, pos, _, _ = _structure_terms(KIN64, out)
    rot = tf.quaternion_to_matrix(KIN64.forward(*(KIN64.tensor(x) for x in (out.root_pos, out.root_quat,
                                                                             out.dof_pos)))[1])
    lowest = (pos[:, s.sole_body] + (rot[:, s.sole_body] @ s.sole_local[..., None])[..., 0])[..., 2] - s.sole_radius
    assert np.abs(lowest.numpy()).max() < 0.005  # every sole point of both feet on the floor: flat
    assert sole_heights(motion, KIN).min() > 0.005  # it started off the floor


def _sole_point_heights(kin: G1Kinematics, motion: RobotMotion) -> tuple[np.ndarray, refine.Structure]:
    """Every sole point's lowest height (T, S) and the structure that lists them."""
    s, _, pos, _, _ = _structure_terms(kin, motion)
    rot = tf.quaternion_to_matrix(kin.forward(*(kin.tensor(x) for x in (motion.root_pos, motion.root_quat,
                                                                         motion.dof_pos)))[1])
    points = pos[:, s.sole_body] + (rot[:, s.sole_body] @ s.sole_local[..., None])[..., 0]
    return (points[..., 2] - s.sole_radius).numpy(), s


def test_a_foot_on_its_toes_keeps_its_front_on_the_floor() -> None:
    """Both feet flat on the floor, the left ankle's target 4 cm up: with only the toes down the sole's
    front points stay on the floor and the heel rises; with no foot down its front rises with it."""
    motion = ground_align(_home(), KIN64)
    keys = _key_positions(motion)
    keys[:, NAMES.index("left_ankle"), 2] += 0.04
    none, toes = np.zeros((T, 2), bool), np.zeros((T, 2), bool)
    toes[:, 0] = True
    cfg = refine.RefineConfig(balance=None, iterations=4, swing=0.0)
    heights = {}
    for name, front in (("toes", toes), ("free", None)):
        out = refine.refine([motion], [keys], [none], NAMES, KIN64, cfg, toes=None if front is None else [front])[0]
        heights[name], s = _sole_point_heights(KIN64, out)
    left = s.sole_side.numpy() % 2 == 0
    front = s.sole_side.numpy() >= 2
    assert front[left].sum() == 5 and (s.sole_local.numpy()[front, 0] > refine_setup.TOE_X).all()
    on_toes = heights["toes"]
    assert np.abs(on_toes[:, left & front]).max() < 0.006  # the toes stay down
    heel = s.sole_local.numpy()[:, 0] < 0.0
    assert on_toes[:, left & heel].min() > 0.025  # the heel is up
    assert heights["free"][:, left & front].min() > on_toes[:, left & front].max() + 0.003  # free: the front rises too
    torch_path = refine.refine([motion], [keys], [none], NAMES, KIN64, cfg, compiled=False, toes=[toes])[0]
    np.testing.assert_allclose(_sole_point_heights(KIN64, torch_path)[0], on_toes, atol=1e-6)


def test_a_hand_inside_the_hip_is_pushed_out() -> None:
    """The left arm folded down into the hip and thigh: the capsule term separates them."""
    motion = _home()
    motion.dof_pos[:, J["left_shoulder_roll_joint"]] = -0.35
    motion.dof_pos[:, J["left_elbow_joint"]] = 0.0

    def worst_overlap(m: RobotMotion) -> float:
        s, root, pos, _, _ = _structure_terms(KIN, m)
        rot = tf.quaternion_to_matrix(KIN.forward(*(KIN.tensor(x) for x in (m.root_pos, m.root_quat, m.dof_pos)))[1])
        ends = pos[:, s.geom_body, None] + (rot[:, s.geom_body, None] @ s.geom_ends[..., None])[..., 0]
        a, b = s.pairs[:, 0], s.pairs[:, 1]
        c1, c2 = jacobians.closest_points(ends[:, a, 0], ends[:, a, 1], ends[:, b, 0], ends[:, b, 1])
        return float((s.geom_radius[a] + s.geom_radius[b] - torch.linalg.vector_norm(c1 - c2, dim=-1)).max())

    assert worst_overlap(motion) > 0.02
    cfg = refine.RefineConfig(key_weights={}, sole=0.0, iterations=4)
    out = refine.refine([motion], [np.zeros((T, len(NAMES), 3))], [np.zeros((T, 2), bool)], NAMES, KIN, cfg)[0]
    assert worst_overlap(out) < 0.005


@pytest.mark.parametrize("iterations", [0])
def test_no_iterations_is_the_identity(iterations: int) -> None:
    motion = _home()
    cfg = refine.RefineConfig(iterations=iterations)
    assert refine.refine([motion], [_key_positions(motion)], [np.ones((T, 2), bool)], NAMES, KIN, cfg) == [motion]


def test_a_correction_that_jumps_between_frames_is_steadied() -> None:
    """Unsmoothed steps toward a wrist target that jumps in one frame (the elbow 0.6 rad): the correction
    is low-passed around the jump, so the refined arm steps less than 0.1 rad a frame (without that, 0.14;
    the last steps' damping is off so that the steps reach the target as far as the prior lets them)."""
    motion = _home()
    other = replace(motion, dof_pos=motion.dof_pos.copy())
    other.dof_pos[T // 2:, J["left_elbow_joint"]] += 0.6
    steps = {}
    for limit in (0.1, 10.0):
        cfg = refine.RefineConfig(key_weights={"left_wrist": 1.0}, collision=0.0, sole=0.0, max_arm_step=1.0,
                                  sharp_iterations=3, max_change_step=limit, goal_smooth=0.0, sharp_damping=0.0,
                                  sharp_leg_damping=0.0)
        out = refine.refine([motion], [_key_positions(other)], [np.zeros((T, 2), bool)], NAMES, KIN, cfg)[0]
        steps[limit] = np.abs(np.diff(out.dof_pos, axis=0)).max()
    assert steps[0.1] < 0.1 < steps[10.0]


def test_a_swing_foot_is_kept_off_the_floor_where_the_human_foot_is_up() -> None:
    """Both feet flat on the floor, neither in stance, the right ankle's target 15 cm up: the swing row
    lifts the right sole to the clearance (only that row acts: no key-body rows)."""
    motion = _home()
    keys = _key_positions(motion)
    keys[:, NAMES.index("right_ankle"), 2] = 0.15
    free = np.zeros((T, 2), bool)
    lifted = {}
    for swing in (0.0, 4.0):
        cfg = refine.RefineConfig(key_weights={}, swing=swing, balance=None, iterations=4)
        out = refine.refine([motion], [keys], [free], NAMES, KIN64, cfg)[0]
        pos, quat = body_poses(out, KIN64)
        sole = KIN64.spec.soles["right"]
        b = KIN64.body_index(sole.body)
        points = pos[:, b, None] + tf.quaternion_apply(torch.tensor(quat[:, b, None]), torch.tensor(sole.points)).numpy()
        lifted[swing] = (points[..., 2] - sole.radius).min()
    assert abs(lifted[0.0]) < 0.005
    assert lifted[4.0] > 0.8 * refine.RefineConfig().clearance_swing


def test_the_coarse_grid_keeps_each_clips_ends_and_interpolates_between() -> None:
    """Clips of 5, 1 and 4 frames at stride 2: their frames 0, 2, 4 / 0 / 0, 2, 3 are solved, and a step
    linear in time within each clip comes back exactly on every frame."""
    coarse = refine._Coarse.of([5, 1, 4], 2, torch.device("cpu"))
    assert coarse.frames.tolist() == [0, 2, 4, 5, 6, 8, 9]
    ramp = torch.tensor(np.r_[np.arange(5.0), 10.0, 20.0 + 3.0 * np.arange(4)])[:, None]
    np.testing.assert_allclose(coarse.spread(coarse.pick(ramp)).numpy(), ramp.numpy())


def test_solving_the_smoothed_steps_on_every_other_frame_changes_little() -> None:
    """Reaching for a moving target: the default (smoothed steps on a 2-frame grid) ends within 2 mm of
    solving every frame."""
    motion = _home(60)
    keys = _key_positions(motion)
    keys[:, NAMES.index("left_wrist")] += np.c_[0.05 * np.sin(np.arange(60) / 6.0), np.zeros(60), np.full(60, 0.05)]
    out = {stride: refine.refine([motion], [keys], [np.ones((60, 2), bool)], NAMES, KIN64,
                                 refine.RefineConfig(coarse_stride=stride))[0] for stride in (1, 2)}
    wrist = KIN64.body_index(g1.KEY_BODIES["left_wrist"])
    reach = {k: body_poses(m, KIN64)[0][:, wrist] for k, m in out.items()}
    assert np.linalg.norm(reach[1] - body_poses(motion, KIN64)[0][:, wrist], axis=-1).mean() > 0.02  # it moved
    assert np.linalg.norm(reach[1] - reach[2], axis=-1).max() < 0.002



def test_a_height_weight_holds_the_pelvis_to_its_goal_height_alone() -> None:
    """Targets 3 cm below and 3 cm beside the home pose's pelvis, feet planted: a heavier height row
    brings the pelvis nearer its goal height and leaves the horizontal pull as it was (the ankles' rows
    resist both)."""
    motion = ground_align(_home(), KIN64)
    goal = _key_positions(motion)
    goal[:, 0] += [0.03, 0.0, -0.03]
    pelvis = KIN64.body_index(g1.KEY_BODIES["pelvis"])
    off = {}
    for hw in ({}, {"pelvis": (1.0, 10.0)}):
        out = refine.refine([motion], [goal], [np.ones((T, 2), bool)], NAMES, KIN64,
                            refine.RefineConfig(axis_weights=hw, balance=None))[0]
        off[len(hw)] = np.abs(body_poses(out, KIN64)[0][:, pelvis] - goal[:, 0]).mean(axis=0)
    assert off[1][2] < 0.75 * off[0][2]
    assert abs(off[1][0] - off[0][0]) < 0.3 * off[0][0]


def test_the_pelvis_height_target_keeps_its_motion() -> None:
    """The key targets are low-passed over ``goal_smooth`` frames (a 2 Hz bob keeps 70 % at 2 frames); the
    pelvis's height target over ``height_smooth`` (0, the default: as given), its horizontal position as the
    others are."""
    frames = 90
    motion = _home(frames)
    goal = _key_positions(motion)
    bob = 0.02 * np.sin(2.0 * np.pi * 2.0 * np.arange(frames) / 30.0)
    goal[:, :, :] += bob[:, None, None]
    cfg = refine.RefineConfig()
    live = [k for k in NAMES if cfg.key_weights.get(k, 0.0) > 0]
    pelvis, wrist = live.index("pelvis"), live.index("left_wrist")
    p = refine_setup.problem([motion], [goal], [np.ones((frames, 2), bool)], NAMES, KIN64, cfg)
    assert p.goal[:, pelvis, 2].tolist() == goal[:, NAMES.index("pelvis"), 2].tolist()
    inner = slice(10, -10)
    assert np.ptp(p.goal[inner, wrist, 2]) == pytest.approx(0.70 * np.ptp(goal[inner, 0, 2]), rel=0.05)
    assert np.ptp(p.goal[inner, pelvis, 0]) == pytest.approx(np.ptp(p.goal[inner, wrist, 2]), rel=1e-9)
    same = refine_setup.problem([motion], [goal], [np.ones((frames, 2), bool)], NAMES, KIN64,
                                replace(cfg, height_smooth=cfg.goal_smooth))
    np.testing.assert_allclose(same.goal[:, pelvis, 2] - goal[:, NAMES.index("pelvis"), 2],
                               same.goal[:, pelvis, 0] - goal[:, NAMES.index("pelvis"), 0], atol=1e-12)


def _moving(frames: int, seed: int) -> tuple[RobotMotion, np.ndarray, np.ndarray]:
    """A home pose swinging its joints (the left hand through the hip), its key targets from another such
    motion 3 cm off, and steps of alternating stance: every term of the refinement acts, balance too."""
    rng = np.random.default_rng(seed)
    motion = _home(frames)
    t = np.arange(frames)[:, None] / 30.0
    swing = 0.25 * np.sin(2.0 * np.pi * rng.uniform(0.3, 1.2, 29) * t + rng.uniform(0, 6.3, 29))
    motion.dof_pos = np.clip(motion.dof_pos + swing, KIN.spec.lower, KIN.spec.upper)
    motion.dof_pos[:, J["left_shoulder_roll_joint"]] = -0.3 + 0.1 * np.sin(4.0 * t[:, 0])
    motion.root_pos = motion.root_pos + np.c_[0.3 * t[:, 0], 0.02 * np.sin(3.0 * t[:, 0]), 0.0 * t[:, 0]]
    other = replace(motion, dof_pos=np.clip(motion.dof_pos + rng.normal(0, 0.1, 29), KIN.spec.lower, KIN.spec.upper),
                    root_pos=motion.root_pos + [0.03, 0.0, 0.01])
    stance = np.ones((frames, 2), bool)
    stance[(np.arange(frames) // 12) % 4 == 1, 0] = False
    stance[(np.arange(frames) // 12) % 4 == 3, 1] = False
    return motion, _key_positions(other), stance


def test_the_compiled_kernels_agree_with_the_torch_path() -> None:
    """Same mathematics: the compiled CPU path and the torch reference (float64) agree to 1e-6 on clips
    where key bodies, soles, swing, capsules and balance all act; the correction itself is centimetres."""
    clips = [_moving(n, seed) for n, seed in ((50, 0), (37, 1))]
    cfg = refine.RefineConfig(axis_weights={"pelvis": (1.0, 10.0)})  # a key body's rows weighted per axis
    args = ([c[0] for c in clips], [c[1] for c in clips], [c[2] for c in clips], NAMES, KIN64, cfg)
    fast, ref = refine.refine(*args, compiled=True), refine.refine(*args, compiled=False)
    for a, b, m in zip(fast, ref, args[0], strict=True):
        assert np.abs(b.dof_pos - m.dof_pos).max() > 0.05
        for f in ("root_pos", "root_quat", "dof_pos"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-6)


def test_the_compiled_forward_kinematics_equal_the_torch_ones() -> None:
    motion = _moving(20, 3)[0]
    pos, rot = refine.refine_cpu.forward(KIN64, refine.structure(KIN64), motion.root_pos, motion.root_quat,
                                         motion.dof_pos)
    ref_pos, ref_quat = body_poses(motion, KIN64)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-12)
    np.testing.assert_allclose(rot, tf.quaternion_to_matrix(torch.tensor(ref_quat)).numpy(), atol=1e-12)


def test_a_clip_is_refined_to_the_same_bytes_alone_and_beside_others() -> None:
    """Clip A refined alone and between B and C in one call: the same bytes (float32 kinematics, as the
    converter runs them)."""
    a, b, c = _moving(45, 4), _moving(61, 5), _moving(8, 6)
    alone = refine.refine([a[0]], [a[1]], [a[2]], NAMES, KIN)[0]
    together = refine.refine(*(list(x) for x in zip(b, a, c, strict=True)), NAMES, KIN)[1]
    for f in ("root_pos", "root_quat", "dof_pos"):
        assert getattr(alone, f).tobytes() == getattr(together, f).tobytes(), f
