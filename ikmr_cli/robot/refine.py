"""Batched refinement of the network's output: a few Gauss-Newton steps on every frame at once (torch).

The network's pose is a good start but a few centimetres off the targets the IK teacher tracks, its
stance feet are not quite flat on the floor and its hands sometimes pass through the hips. Each step
linearises, per frame, these weighted residuals around the current pose and solves the 35 x 35 normal
equations of the root (translation, rotation) and the 29 joints, for all frames in one batched solve:

- key bodies toward their targets (the scaled human keypoints with planted ankles);
- in stance (the human's foot contacts), every sole point of that foot at floor height: flat on z = 0;
- in swing, where the human's ankle is clearly up, no sole point below ``clearance_swing`` (a foot
  skimming the floor drags: the validator counts it as a sliding contact);
- listed capsule pairs (``g1.ARM_GEOMS`` against ``g1.BODY_GEOMS``, arm against arm, leg against leg)
  kept ``clearance`` apart;
- a prior that keeps the result near the network's output (so its smoothness and its robustness to
  source noise stay: the prior's pull is what the targets must overcome).

Balance: after each of the first ``balance_passes`` steps the body (root and the targets above the feet)
is shifted over the stance foot so that the floor can carry the motion (``robot.balance``: the ZMP into
the sole); the feet's rows then bend the legs to keep the feet where they were.

Temporal smoothness: the key targets are low-passed over ``goal_smooth`` frames (mocap jitter becomes
acceleration the floor cannot supply), and each step's update is low-passed over neighbouring frames (a Gaussian of
``smooth_frames``) before it is applied, so a correction is never a per-frame jitter. Joint limits:
every step is clipped into them (projected Gauss-Newton). Jacobians are geometric: the point p on a
body moved by hinge j with world axis a through o changes by a x (p - o) per radian, so a directional
derivative n . (a x (p - o)) is a . (p x n) - n . (a x o), two small contractions per frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import torch
from pytorch_kinematics import transforms as tf
from scipy.ndimage import gaussian_filter1d

from ikmr_cli.robot import g1
from ikmr_cli.robot.balance import BalanceConfig, root_shifts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion

NUM_VARS = 6 + len(g1.DOF_ORDER)  # root translation, root rotation (world axis-angle), joints

# Key-body weights (per m^2 of error), those of the IK teacher's position tasks (teacher/ik.py).
KEY_WEIGHTS: dict[str, float] = {
    "pelvis": 1.0, "left_shoulder": 1.0, "right_shoulder": 1.0, "left_knee": 0.1, "right_knee": 0.1,
    "left_ankle": 4.0, "right_ankle": 4.0, "left_elbow": 0.5, "right_elbow": 0.5, "left_wrist": 1.0,
    "right_wrist": 1.0,
}  # fmt: skip


@dataclass(frozen=True)
class RefineConfig:
    """Weights (relative to a key body of weight 1 off by 1 m) and step settings; see the module doc."""

    iterations: int = 3
    key_weights: dict[str, float] = field(default_factory=lambda: dict(KEY_WEIGHTS))
    dof_prior: float = 0.02  # per rad^2 of joint change from the network's output
    root_prior: float = 1.0  # per m^2 of root translation change
    tilt_prior: float = 0.1  # per rad^2 of root rotation change
    sole: float = 4.0  # per m^2 of a stance sole point's height, each point
    swing: float = 2.0  # per m^2 of a swing sole point's height below ``clearance_swing``, each point
    clearance_swing: float = 0.04  # m
    swing_lift: tuple[float, float] = (0.06, 0.09)  # m, ankle target height: the swing row's weight ramps 0 -> 1
    collision: float = 100.0  # per m^2 of a capsule pair's overlap (beyond the clearance)
    clearance: float = 0.01  # m
    activation: float = 0.03  # m: a pair's row is live from this far outside the clearance (see _linearise)
    smooth_frames: float = 2.0  # Gaussian std (frames) of each step's update over time; 0: off
    goal_smooth: float = 2.0  # Gaussian std (frames) of the key targets over time (mocap jitter); 0: off
    contact_ramp_frames: float = 2.0  # Gaussian std (frames) of the stance weights' rise and fall
    sharp_iterations: int = 1  # the last steps are not smoothed (so that short collisions are resolved)
    damping: float = 1e-4
    balance: BalanceConfig | None = field(default_factory=BalanceConfig)  # ``robot.balance``; None: off
    balance_passes: int = 2  # the body is shifted over the stance foot after each of the first steps
    max_change_step: float = 0.1  # rad the joint correction may change by from one frame to the next
    max_arm_step: float = 0.1  # rad an arm joint may move in one step (0.3 measured: 9 frames on ten
    # held-out clips with a wrist or shoulder jump over 0.5 rad, the checker's discontinuity; 0.1: none)


@dataclass(frozen=True)
class _Structure:
    """The chain and shapes the Jacobians need, once per model (tensors on the kinematics' device)."""

    joint_body: torch.Tensor  # (J,) body moved by each joint
    axis: torch.Tensor  # (J, 3) joint axis in its body's frame
    moves: torch.Tensor  # (B, J) 1 where joint j moves body b
    geom_body: torch.Tensor  # (G, 2): capsules' bodies (both ends on one body)
    geom_ends: torch.Tensor  # (G, 2, 3) capsule segment ends in the body frame (a sphere: twice its centre)
    geom_radius: torch.Tensor  # (G,)
    pairs: torch.Tensor  # (P, 2) geom rows of the capsule pairs kept apart
    sole_body: torch.Tensor  # (S,) foot body of every sole point
    sole_side: torch.Tensor  # (S,) 0 left, 1 right
    sole_local: torch.Tensor  # (S, 3)
    sole_radius: torch.Tensor  # (S,)


def _pair_names() -> list[tuple[str, str]]:
    arms, legs = g1.ARM_GEOMS, g1.LEG_GEOMS
    pairs = [(a, b) for side in arms for a in arms[side] for b in g1.BODY_GEOMS]
    pairs += [(a, b) for a in arms["left"] for b in arms["right"]]
    pairs += [(a, b) for a in legs["left"] for b in legs["right"]]
    return pairs


@lru_cache(maxsize=8)
def _structure(kin: G1Kinematics) -> _Structure:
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
    return _Structure(
        joint_body=torch.as_tensor(joint_body, device=kin.device),
        axis=t(model.jnt_axis[jids]),
        moves=t(moves),
        geom_body=torch.as_tensor(np.array(body), device=kin.device),
        geom_ends=t(np.array(ends)),
        geom_radius=t(np.array(radius)),
        pairs=torch.as_tensor([[row[a], row[b]] for a, b in pair_names], device=kin.device),
        sole_body=torch.as_tensor(np.concatenate([np.full(len(s.points), bid[s.body]) for s in soles]),
                                  device=kin.device),
        sole_side=torch.as_tensor(np.concatenate([np.full(len(s.points), i) for i, s in enumerate(soles)]),
                                  device=kin.device),
        sole_local=t(np.concatenate([s.points for s in soles])),
        sole_radius=t(np.concatenate([s.radius for s in soles])),
    )


def _point_jacobian(p: torch.Tensor, body: torch.Tensor, root: torch.Tensor, axes: torch.Tensor,
                    moment: torch.Tensor, moves: torch.Tensor, rows: tuple[int, ...] = (0, 1, 2)) -> torch.Tensor:
    """d p_i / dx (N, P, len(rows), NUM_VARS) of world points p (N, P, 3) fixed on ``body`` (P,), for the
    coordinates i in ``rows`` (the soles need only their height)."""
    n, m = p.shape[:2]
    jac = p.new_zeros(n, m, len(rows), NUM_VARS)
    v = p - root[:, None]
    a = [axes[:, None, :, i] for i in range(3)]  # (N, 1, J)
    q = [p[:, :, None, i] for i in range(3)]  # (N, P, 1)
    mask = moves[body]  # (P, J)
    for r, i in enumerate(rows):
        j, k = (i + 1) % 3, (i + 2) % 3
        jac[:, :, r, i] = 1.0
        # Rotation columns: (e_c x v)_i, i.e. v_k for c = j and -v_j for c = k.
        jac[:, :, r, 3 + j], jac[:, :, r, 3 + k] = v[..., k], -v[..., j]
        # Joint columns: a x p - a x o, zero where the joint does not move the point's body.
        jac[:, :, r, 6:] = (a[j] * q[k] - a[k] * q[j] - moment[:, None, :, i]) * mask
    return jac


def _directional(p: torch.Tensor, body: torch.Tensor, n: torch.Tensor, root: torch.Tensor, axes: torch.Tensor,
                 moment: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """d(n . p)/dx (L, NUM_VARS) of L world points p (L, 3) on ``body`` (L,) along n (L, 3); ``root``,
    ``axes`` and ``moment`` are those of each point's frame (L, ...)."""
    rot = torch.linalg.cross(p - root, n)  # n . (w x v) = w . (v x n)
    dof = (axes * torch.linalg.cross(p, n)[:, None]).sum(-1) - (n[:, None] * moment).sum(-1)
    return torch.cat([n, rot, dof * moves[body]], dim=-1)


def _closest(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest points of segments p1-q1 and p2-q2 (…, 3) (a degenerate segment is its point)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1).clamp_min(1e-12), (d2 * d2).sum(-1).clamp_min(1e-12)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    s = ((b * f - c * e) / (a * e - b * b).clamp_min(1e-12)).clamp(0, 1)
    t = ((b * s + f) / e).clamp(0, 1)
    s = ((b * t - c) / a).clamp(0, 1)
    return p1 + s[..., None] * d1, p2 + t[..., None] * d2


def _smooth(x: np.ndarray, lengths: Sequence[int], sigma: float) -> np.ndarray:
    if sigma <= 0:
        return x
    out = np.empty_like(x)
    start = 0
    for n in lengths:
        out[start:start + n] = gaussian_filter1d(x[start:start + n], sigma, axis=0, mode="nearest")
        start += n
    return out


def _steady(change: np.ndarray, lengths: Sequence[int], limit: float) -> np.ndarray:
    """The joint correction (N, J) low-passed where it changes by more than ``limit`` rad from one frame
    to the next (and on the two frames around): the network's own joint steps come through, but a
    correction that turns on in one frame (a pair going live, a stance starting) cannot add a jump."""
    smooth = _smooth(change, lengths, 2.0)
    jump = np.zeros_like(change)
    start = 0
    for n in lengths:
        step = np.abs(np.diff(change[start:start + n], axis=0))
        jump[start:start + n - 1] = np.maximum(jump[start:start + n - 1], step)
        jump[start + 1:start + n] = np.maximum(jump[start + 1:start + n], step)
        start += n
    weight = np.clip(jump / limit - 1.0, 0.0, 1.0)
    weight = np.maximum(weight, _smooth(weight, lengths, 1.0) * 2.0).clip(0.0, 1.0)
    return weight * smooth + (1.0 - weight) * change


def refine(motions: Sequence[RobotMotion], targets: Sequence[np.ndarray], contacts: Sequence[np.ndarray],
           key_names: Sequence[str], kin: G1Kinematics, cfg: RefineConfig = RefineConfig()) -> list[RobotMotion]:
    """Refined copies of ``motions`` (one rate): ``targets`` (T, K, 3) per clip for the key bodies
    ``key_names`` (``g1.KEY_BODIES`` keys), ``contacts`` (T, 2) left/right stance per clip."""
    if not motions or cfg.iterations < 1:
        return list(motions)
    lengths = [m.num_frames for m in motions]
    s = _structure(kin)
    t = kin.tensor
    root = t(np.concatenate([m.root_pos for m in motions]))
    quat = t(np.concatenate([m.root_quat for m in motions]))
    net_dof = np.concatenate([m.dof_pos for m in motions])
    dof = t(net_dof)
    goals = _smooth(np.concatenate(targets), lengths, cfg.goal_smooth)
    goal = t(goals)
    # A swing sole is kept above the floor where the human's own foot is clearly up (its ankle target).
    ankles = [list(key_names).index(k) for k in ("left_ankle", "right_ankle")]
    lo, hi = cfg.swing_lift
    lifted = t(np.clip((goals[:, ankles, 2] - lo) / (hi - lo), 0.0, 1.0))  # (N, 2)
    # Stance weights ramp in and out over a few frames, so a foot is not pulled flat in one frame.
    contact = np.concatenate(contacts)
    planted = contact.astype(bool)  # what balance judges single support by
    stance = t(_smooth(contact.astype(np.float64), lengths, cfg.contact_ramp_frames))
    live = [i for i, k in enumerate(key_names) if cfg.key_weights.get(k, 0.0) > 0]
    goal = goal[:, live]
    share = t([0.0 if "ankle" in key_names[i] else 0.5 if "knee" in key_names[i] else 1.0 for i in live])
    weight = torch.sqrt(t([cfg.key_weights[key_names[i]] for i in live]))
    key_body = torch.as_tensor([kin.body_index(g1.KEY_BODIES[key_names[i]]) for i in live], dtype=torch.long,
                               device=kin.device)
    lower, upper = t(kin.spec.lower), t(kin.spec.upper)
    prior = t(np.r_[np.full(3, cfg.root_prior), np.full(3, cfg.tilt_prior), np.full(len(lower), cfg.dof_prior)])
    total = torch.zeros(len(dof), NUM_VARS, dtype=kin.dtype, device=kin.device)  # change from the network
    arm = [6 + j for j, n in enumerate(kin.spec.joint_names) if any(p in n for p in ("shoulder", "elbow", "wrist"))]
    reach = torch.full((NUM_VARS,), float("inf"), dtype=kin.dtype, device=kin.device)
    reach[arm] = cfg.max_arm_step
    fk = None  # FK of the current pose, when already known
    with torch.no_grad():
        for it in range(cfg.iterations):
            fk = kin.forward(root, quat, dof) if fk is None else fk
            hess, grad = _normal_equations(root, fk, goal, stance, lifted, weight, key_body, s, cfg)
            hess = hess + torch.diag_embed(prior + cfg.damping)
            grad = grad + prior * total
            step = -torch.cholesky_solve(grad[..., None], torch.linalg.cholesky(hess))[..., 0]
            # A trust region on the arms: no arm joint moves more than max_arm_step (rad) in a step,
            # so that a capsule pair live in one frame and not in the next cannot make a jump there.
            step = torch.maximum(torch.minimum(step, reach), -reach)
            if it < cfg.iterations - cfg.sharp_iterations:
                step = t(_smooth(step.cpu().numpy(), lengths, cfg.smooth_frames))
            total = total + step
            root = root + step[:, :3]
            quat = tf.quaternion_multiply(tf.axis_angle_to_quaternion(step[:, 3:6]), quat)
            dof = torch.minimum(torch.maximum(dof + step[:, 6:], lower), upper)
            # Balance only where a step follows: its leg rows are what bring the feet back.
            if cfg.balance is not None and it < min(cfg.balance_passes, cfg.iterations - 1):
                root, goal, fk = _balanced(root, quat, dof, goal, planted, share, lengths, motions[0].fps, kin,
                                           cfg.balance)
            else:
                fk = None
    change = _steady(dof.cpu().double().numpy() - net_dof, lengths, cfg.max_change_step)
    dof = torch.minimum(torch.maximum(t(net_dof + change), lower), upper)
    out = []
    bounds = np.cumsum(lengths)[:-1]
    quat = quat * torch.where(quat[:, :1] < 0, -1.0, 1.0)
    for m, r, q, d in zip(motions, *(np.split(x.cpu().double().numpy(), bounds) for x in (root, quat, dof)),
                          strict=True):
        out.append(replace(m, root_pos=r, root_quat=q, dof_pos=d))
    return out


def _balanced(root, quat, dof, goal, stance: np.ndarray, share, lengths, fps, kin, cfg: BalanceConfig):
    """Root and key targets moved by the balance shift (``robot.balance``): the feet stay, the knees go half
    way, the rest of the body all the way; the prior's anchor moves with them. Also the shifted pose's FK
    (a root translation moves every body by it)."""
    pos, bq = kin.forward(root, quat, dof)
    shift = kin.tensor(root_shifts(pos, bq, stance, lengths, fps, kin, cfg))
    move = torch.nn.functional.pad(shift, (0, 1))  # (N, 3)
    goal = goal.clone()
    goal[..., :2] += share[None, :, None] * shift[:, None]
    return root + move, goal, (pos + move[:, None], bq)


def _normal_equations(root, fk, goal, planted, lifted, weight, key_body, s: _Structure,
                      cfg: RefineConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """J^T J (N, V, V) and J^T r (N, V) of the weighted residuals at the current pose (V = NUM_VARS).
    Sole and capsule rows exist only where they are live (a planted foot, a pair within reach), so
    they are formed for those (frame, row) entries alone and added into their frames."""
    pos, bq = fk  # FK of the pose (positions (N, B, 3), wxyz quaternions)
    rot = tf.quaternion_to_matrix(bq)  # (N, B, 3, 3)
    axes = (rot[:, s.joint_body] @ s.axis[..., None])[..., 0]  # (N, J, 3) world joint axes
    moment = torch.linalg.cross(axes, pos[:, s.joint_body])  # a x o
    n = len(root)
    # Key bodies toward their targets.
    p = pos[:, key_body]
    jac = (weight[:, None, None] * _point_jacobian(p, key_body, root, axes, moment, s.moves)).reshape(n, -1, NUM_VARS)
    res = (weight[:, None] * (p - goal)).reshape(n, -1)
    hess = jac.transpose(1, 2) @ jac
    grad = (jac.transpose(1, 2) @ res[..., None])[..., 0]
    # Planted soles on the floor: every sole point's lowest height to 0 (the foot flat on z = 0).
    b = s.sole_body
    point = pos[:, b] + (rot[:, b] @ s.sole_local[..., None])[..., 0]  # (N, S, 3)
    # Swing soles above the clearance (a foot skimming the floor would drag: a one-sided row).
    height = point[..., 2] - s.sole_radius
    stance = planted[:, s.sole_side]
    low = height < cfg.clearance_swing
    swing = cfg.swing * (1.0 - stance) * lifted[:, s.sole_side] * low
    w = cfg.sole * stance + swing  # (N, S)
    r = cfg.sole * stance * height + swing * (height - cfg.clearance_swing)
    jac = _point_jacobian(point, b, root, axes, moment, s.moves, rows=(2,))[:, :, 0]
    hess = hess + jac.transpose(1, 2) @ (w[..., None] * jac)
    grad = grad + (jac.transpose(1, 2) @ r[..., None])[..., 0]
    # Capsule pairs apart: overlap beyond the clearance along the line between the closest points.
    body = s.geom_body
    ends = pos[:, body, None] + (rot[:, body, None] @ s.geom_ends[..., None])[..., 0]  # (N, G, 2, 3)
    a, b = s.pairs[:, 0], s.pairs[:, 1]
    c1, c2 = _closest(ends[:, a, 0], ends[:, a, 1], ends[:, b, 0], ends[:, b, 1])
    gap = c1 - c2
    dist = torch.linalg.vector_norm(gap, dim=-1).clamp_min(1e-9)
    overlap = s.geom_radius[a] + s.geom_radius[b] + cfg.clearance - dist  # (N, P)
    # A row is live slightly outside the clearance too, with a zero residual: there it only resists
    # motion along the normal, so the prior cannot pull a pair just pushed apart straight back in (a
    # hinge that switched off outside would make the steps oscillate).
    f, k = torch.nonzero(overlap > -cfg.activation, as_tuple=True)
    if len(f):
        normal = gap[f, k] / dist[f, k, None]
        frame = (root[f], axes[f], moment[f], s.moves)
        rows = (_directional(c1[f, k], body[a[k]], normal, *frame) - _directional(c2[f, k], body[b[k]], normal, *frame))
        _add_rows(hess, grad, f, np.sqrt(cfg.collision), -rows, overlap[f, k].clamp_min(0.0))
    return hess, grad


def _add_rows(hess: torch.Tensor, grad: torch.Tensor, frame: torch.Tensor, weight: float, rows: torch.Tensor,
              res: torch.Tensor) -> None:
    """Add weighted residual rows (L, V) with residuals (L,), each of its ``frame``, into J^T J and J^T r."""
    rows = weight * rows
    hess.index_add_(0, frame, rows[:, :, None] * rows[:, None, :])
    grad.index_add_(0, frame, rows * (weight * res)[:, None])
