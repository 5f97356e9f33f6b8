"""The refinement's settings, the G1 structure its rows are formed on, and one call's clips as arrays.

Shared by the torch path (``robot.refine``) and the compiled CPU path (``robot.refine_cpu``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import g1
from ikmr_cli.robot.balance import BalanceConfig
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.temporal import smooth_clips, spread_share

NUM_VARS = 6 + len(g1.DOF_ORDER)  # root translation, root rotation (world axis-angle), joints
TOE_X = 0.11  # m forward of the ankle-roll link's origin: the sole's front points, which stay on the floor
# while the heel is up (a foot pushing off, a forefoot stance, a toe stand)

# Key-body weights (per m^2 of error), those of the IK teacher's position tasks (teacher/ik.py) but for
# the ankles, 1.5x the teacher's: they hold a standing foot where it is planted against the joints'
# damping in the last step (``RefineConfig.sharp_damping``; held-out clips with 0.05 on every joint, the
# ankles at 4: stance sliding 2.40 cm/s, ``foot_skating`` passing 32 %; at 6: 2.24 cm/s and 40 %).
KEY_WEIGHTS: dict[str, float] = {
    "pelvis": 1.0, "left_shoulder": 1.0, "right_shoulder": 1.0, "left_knee": 0.1, "right_knee": 0.1,
    "left_ankle": 6.0, "right_ankle": 6.0, "left_elbow": 0.5, "right_elbow": 0.5, "left_wrist": 1.0,
    "right_wrist": 1.0,
}  # fmt: skip
# Key bodies whose horizontal and height rows weigh other than ``KEY_WEIGHTS`` says: (horizontal, height)
# per m^2. The goals' pelvis height is rebuilt from the source's standing legs
# (``teacher.contact.source_vertical``) at the level of the network's (``RefineConfig.goal_level_s``). Its
# row outweighs the prior on the joints, which would keep the network's own bob (2.6 times the source's
# on cmu_02_01); the ankles' horizontal rows hold the planted feet while the legs take that height
# (docs/evaluation/vertical.md: held-out walks within 0.8-1.25x of the source's range 28 of 28 at these
# weights, 20 of 28 with the pelvis's height at 20 and the ankles at 6).
AXIS_WEIGHTS: dict[str, tuple[float, float]] = {
    "pelvis": (1.0, 60.0), "left_ankle": (12.0, 6.0), "right_ankle": (12.0, 6.0),
}


@dataclass(frozen=True)
class RefineConfig:
    """Weights (relative to a key body of weight 1 off by 1 m) and step settings; see the module doc."""

    iterations: int = 3
    key_weights: dict[str, float] = field(default_factory=lambda: dict(KEY_WEIGHTS))
    axis_weights: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(AXIS_WEIGHTS))  # the
    # listed key bodies' (horizontal, height) weights, in place of their ``key_weights``
    goal_level_s: float = 3.0  # s: the pelvis goal's level follows the network's grounded pelvis, low-passed
    # over this (``robot.flight.levelled``; pipeline.infer applies it); 0: the goals' own level. The source's
    # level asks the knees to bend more than the teacher's do (key bodies 0.05 cm further from it)
    dof_prior: float = 0.02  # per rad^2 of joint change from the network's output
    root_prior: float = 1.0  # per m^2 of root translation change
    tilt_prior: float = 0.1  # per rad^2 of root rotation change
    sole: float = 4.0  # per m^2 of a stance sole point's height, each point
    swing: float = 2.0  # per m^2 of a swing sole point's height below ``clearance_swing``, each point
    clearance_swing: float = 0.05  # m: 2 cm over the checker's 3 cm contact band
    swing_lift: tuple[float, float] = (0.035, 0.065)  # m, ankle target height over which the swing row's weight
    # ramps 0 -> 1: from the G1's standing ankle height (3.45 cm, a foot at rest is left alone) to 3 cm above
    collision: float = 100.0  # per m^2 of a capsule pair's overlap (beyond the clearance)
    clearance: float = 0.01  # m
    activation: float = 0.03  # m: a pair's row is live from this far outside the clearance (see _linearise)
    smooth_frames: float = 2.0  # Gaussian std (frames) of each step's update over time; 0: off
    goal_smooth: float = 2.0  # Gaussian std (frames) of the key targets over time (mocap jitter); 0: off
    height_smooth: float = 0.0  # the same for the pelvis's height target, which is rebuilt from the standing
    # legs (``teacher.contact.source_vertical``: the root's noise is not in it); at ``goal_smooth``'s 2 frames a
    # walk's 2 Hz bob kept 70 % of its amplitude
    contact_ramp_frames: float = 2.0  # Gaussian std (frames) of the stance weights' rise and fall
    sharp_iterations: int = 1  # the last steps are solved on every frame and smoothed only in part (see
    # ``sharp_share``), so that short collisions are resolved and the standing feet stay put
    sharp_smooth_frames: float = 0.7  # Gaussian std (frames) of the last steps' smoothed share; 0: off
    sharp_spread_frames: float = 1.0  # Gaussian std (frames) of the sharp share's fall-off around a collision
    sharp_stance_root: float = 0.9  # share of the root's horizontal step kept sharp while a foot stands
    sharp_damping: float = 0.15  # per rad^2 of a joint's own last step (not of its change from the network: the
    # prior's pull stays): the frame-by-frame step pushes capsules apart and plants the feet with less of the
    # small, cheap joint turns (wrists, waist) that follow the targets' jitter frame to frame (``sharp_diagonal``)
    sharp_leg_damping: float = 0.01  # the same on the hips, knees and ankles, which plant the standing feet and
    # carry the balance: damped like the others (0.05) they left 6.4-7.5 % of generated walks' frames beyond
    # what the floor can support (2.4-3.7 % undamped); 0.01 with 0.15 elsewhere keeps both
    coarse_stride: int = 2  # the smoothed steps are solved on every n-th frame and interpolated; 1: all
    damping: float = 1e-4
    balance: BalanceConfig | None = field(default_factory=BalanceConfig)  # ``robot.balance``; None: off
    balance_passes: int = 2  # the body is shifted over the stance foot after each of the first steps
    max_change_step: float = 0.3  # rad the joint correction may change by from one frame to the next
    max_joint_step: float = 0.4  # rad a refined joint (or the root's rotation) may step by from one frame to
    # the next where the correction adds to it: under the checker's 0.5 rad discontinuity
    max_arm_step: float = 0.3  # rad an arm joint may move in one step. Held-out clips failing self_collision:
    # 38 of 53 at 0.1 (with max_change_step 0.1, the hand's short passes through the hip were smoothed
    # away), 29 at 0.3 with the caps above, and none newly failing discontinuity


@dataclass(frozen=True)
class Structure:
    """The chain and shapes the Jacobians need, once per model (tensors on the kinematics' device)."""

    joint_body: torch.Tensor  # (J,) body moved by each joint
    axis: torch.Tensor  # (J, 3) joint axis in its body's frame
    moves: torch.Tensor  # (B, J) 1 where joint j moves body b
    geom_body: torch.Tensor  # (G, 2): capsules' bodies (both ends on one body)
    geom_ends: torch.Tensor  # (G, 2, 3) capsule segment ends in the body frame (a sphere: twice its centre)
    geom_radius: torch.Tensor  # (G,)
    pairs: torch.Tensor  # (P, 2) geom rows of the capsule pairs kept apart
    sole_body: torch.Tensor  # (S,) foot body of every sole point
    sole_side: torch.Tensor  # (S,) the stance column of each sole point: 0 left, 1 right; front points
    # (``TOE_X``) 2 left, 3 right
    sole_local: torch.Tensor  # (S, 3)
    sole_radius: torch.Tensor  # (S,)


def _pair_names() -> list[tuple[str, str]]:
    arms, legs = g1.ARM_GEOMS, g1.LEG_GEOMS
    pairs = [(a, b) for side in arms for a in arms[side] for b in g1.BODY_GEOMS]
    pairs += [(a, b) for a in arms["left"] for b in arms["right"]]
    pairs += [(a, b) for a in legs["left"] for b in legs["right"]]
    return pairs


@lru_cache(maxsize=8)
def structure(kin: G1Kinematics) -> Structure:
    model = g1.load_mj_model(kin.spec.xml, scene=False)
    names = kin.body_names
    bid = {n: i for i, n in enumerate(names)}  # kinematics body index = MuJoCo body id - 1
    jids = [model.joint(n).id for n in kin.spec.joint_names]
    joint_body = np.array([bid[model.body(model.jnt_bodyid[j]).name] for j in jids])
    moves = np.zeros((len(names), len(jids)))
    for b in range(len(names)):
        chain, k = set(), b + 1
        while k > 0:
            chain.add(k - 1)
            k = int(model.body_parentid[k])
        moves[b] = np.isin(joint_body, list(chain))
    pair_names = _pair_names()
    geoms = sorted({g for pair in pair_names for g in pair})
    row = {g: i for i, g in enumerate(geoms)}
    ends, radius, body = [], [], []
    for name in geoms:
        g = model.geom(name)
        half = g.size[1] if model.geom_type[g.id] == 3 else 0.0  # capsule half length; sphere: 0
        axis = tf.quaternion_apply(torch.tensor(g.quat, dtype=torch.float64), torch.tensor([0.0, 0.0, half],
                                   dtype=torch.float64)).numpy()
        ends.append([g.pos - axis, g.pos + axis])
        radius.append(g.size[0])
        body.append(bid[model.body(model.geom_bodyid[g.id]).name])
    soles = [kin.spec.soles[s] for s in ("left", "right")]
    t = kin.tensor
    return Structure(
        joint_body=torch.as_tensor(joint_body, device=kin.device),
        axis=t(model.jnt_axis[jids]),
        moves=t(moves),
        geom_body=torch.as_tensor(np.array(body), device=kin.device),
        geom_ends=t(np.array(ends)),
        geom_radius=t(np.array(radius)),
        pairs=torch.as_tensor([[row[a], row[b]] for a, b in pair_names], device=kin.device),
        sole_body=torch.as_tensor(np.concatenate([np.full(len(s.points), bid[s.body]) for s in soles]),
                                  device=kin.device),
        sole_side=torch.as_tensor(np.concatenate([i + 2 * (s.points[:, 0] > TOE_X) for i, s in enumerate(soles)]),
                                  device=kin.device),
        sole_local=t(np.concatenate([s.points for s in soles])),
        sole_radius=t(np.concatenate([s.radius for s in soles])),
    )


@dataclass(frozen=True)
class Problem:
    """A call's clips laid end to end (numpy, float64) as both paths take them: the pose to refine, the
    smoothed key targets of the live key bodies and the stance and swing weights, per frame."""

    lengths: list[int]
    fps: float
    root: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) wxyz
    dof: np.ndarray  # (N, J)
    goal: np.ndarray  # (N, K, 3) targets of the live key bodies
    lifted: np.ndarray  # (N, 2) swing weights' ramp by the ankle target's height (a sole point's foot:
    # ``Structure.sole_side`` % 2)
    stance: np.ndarray  # (N, 4) stance weights (ramped): the planted feet's (heel down), then the front
    # points' (heel or toe down)
    planted: np.ndarray  # (N, 2) bool: what balance judges single support by
    share: np.ndarray  # (K,) how much of a balance shift each key target takes
    weight: np.ndarray  # (K, 3) square roots of the key weights, per axis (x, y, z)
    key_body: np.ndarray  # (K,) kinematics body index of each live key


def problem(motions: Sequence[RobotMotion], targets: Sequence[np.ndarray], contacts: Sequence[np.ndarray],
             key_names: Sequence[str], kin: G1Kinematics, cfg: RefineConfig,
             toes: Sequence[np.ndarray] | None = None) -> Problem:
    """``contacts`` (T, 2) per clip: the planted feet, every sole point held on the floor; ``toes`` (T, 2): the
    feet whose front points are (a heel or a toe down; None: ``contacts``)."""
    lengths = [m.num_frames for m in motions]
    raw = np.concatenate(targets).astype(np.float64)
    goals = smooth_clips(raw, lengths, cfg.goal_smooth)
    if cfg.height_smooth != cfg.goal_smooth:
        pelvis = list(key_names).index("pelvis")
        goals[:, pelvis, 2] = smooth_clips(raw[:, pelvis, 2], lengths, cfg.height_smooth)
    # A swing sole is kept above the floor where the human's own foot is clearly up (its ankle target).
    ankles = [list(key_names).index(k) for k in ("left_ankle", "right_ankle")]
    lo, hi = cfg.swing_lift
    # Stance weights ramp in and out over a few frames, so a foot is not pulled flat in one frame.
    contact = np.concatenate(contacts)
    front = contact if toes is None else np.concatenate(toes)
    live = [i for i, k in enumerate(key_names) if cfg.key_weights.get(k, 0.0) > 0]
    return Problem(
        lengths=lengths, fps=motions[0].fps,
        root=np.concatenate([m.root_pos for m in motions]).astype(np.float64),
        quat=np.concatenate([m.root_quat for m in motions]).astype(np.float64),
        dof=np.concatenate([m.dof_pos for m in motions]).astype(np.float64),
        goal=goals[:, live], lifted=np.clip((goals[:, ankles, 2] - lo) / (hi - lo), 0.0, 1.0),
        stance=smooth_clips(np.concatenate([contact, front], axis=1).astype(np.float64), lengths,
                            cfg.contact_ramp_frames),
        planted=contact.astype(bool),
        share=np.array([0.0 if "ankle" in key_names[i] else 0.5 if "knee" in key_names[i] else 1.0 for i in live]),
        weight=np.sqrt(np.reshape([_axis_weights(cfg, key_names[i]) for i in live], (-1, 3))),
        key_body=np.array([kin.body_index(g1.KEY_BODIES[key_names[i]]) for i in live], dtype=np.int64),
    )


def _axis_weights(cfg: RefineConfig, key: str) -> list[float]:
    """A key body's weights on its x, y and z rows."""
    w = cfg.key_weights[key]
    across, up = cfg.axis_weights.get(key, (w, w))
    return [across, across, up]


def step_prior(kin: G1Kinematics, cfg: RefineConfig) -> np.ndarray:
    """The prior's weight per variable (V,): root translation, root rotation, joints."""
    return np.r_[np.full(3, cfg.root_prior), np.full(3, cfg.tilt_prior), np.full(len(kin.spec.lower), cfg.dof_prior)]


def sharp_diagonal(kin: G1Kinematics, cfg: RefineConfig) -> np.ndarray:
    """What a last step adds to its normal equations' diagonal (V,) beyond the prior and ``damping``:
    ``sharp_damping`` on the joints, ``sharp_leg_damping`` on the legs'. It damps the step alone; the
    prior's pull on the change so far stays."""
    diag = np.r_[np.zeros(6), np.full(len(kin.spec.lower), cfg.sharp_damping)]
    diag[np.concatenate(LEG_COLUMNS)] = cfg.sharp_leg_damping
    return diag


def arm_reach(kin: G1Kinematics, cfg: RefineConfig) -> np.ndarray:
    """The trust region of a step (V,): ``max_arm_step`` on the arm joints, unbounded elsewhere."""
    reach = np.full(NUM_VARS, np.inf)
    reach[[6 + j for j, n in enumerate(kin.spec.joint_names) if any(p in n for p in ("shoulder", "elbow", "wrist"))]] \
        = cfg.max_arm_step
    return reach


LEG_COLUMNS = tuple(np.array([6 + j for j, n in enumerate(g1.DOF_ORDER)
                              if n.startswith(tuple(f"{side}_{part}" for part in ("hip", "knee", "ankle")))])
                    for side in ("left", "right"))  # each leg's variables (left, right)


def sharp_share(deepest: np.ndarray, stance: np.ndarray, lengths: Sequence[int], cfg: RefineConfig) -> np.ndarray:
    """How much of a last step (N, V) is kept as solved, per frame and variable, the rest low-passed: all of
    it on the joints that separate an interpenetrating capsule pair (``deepest`` > 0, (N, V)), on its frames
    and partly around them; on a standing foot's leg (the ramped ``stance`` (N, 4), ``Problem.stance``: on its
    heel or on its toes) and the root's rotation; and ``sharp_stance_root`` of the root's horizontal step
    while a foot stands. Held-out clips (53), sharp everywhere -> this, without the last step's joint
    damping and with the ankles at 4: joint jerk 377 -> 295 rad/s^3, stance sliding 2.49 -> 2.46 cm/s, self-collision
    frames 1.44 -> 1.42 %, residual 0.0166 -> 0.0164 BW. The root's horizontal step is the trade: low-passed
    too, sliding 2.93 cm/s and residual 0.0144 BW; all sharp, 2.47 and 0.0169 (stance taken as > 0.5)."""
    keep = spread_share(deepest > 0.0, lengths, cfg.sharp_spread_frames)
    stance = stance.reshape(len(stance), -1, 2).max(axis=1)  # a foot stands on its heel or on its toes
    standing = stance.max(1)
    for side, cols in enumerate(LEG_COLUMNS):
        keep[:, cols] = np.maximum(keep[:, cols], stance[:, side:side + 1])
    keep[:, 3:6] = np.maximum(keep[:, 3:6], standing[:, None])
    keep[:, :2] = np.maximum(keep[:, :2], cfg.sharp_stance_root * standing[:, None])
    return keep
