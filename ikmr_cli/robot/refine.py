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
``smooth_frames``) before it is applied, so a correction is never a per-frame jitter; those smoothed
steps are solved on every ``coarse_stride``-th frame only and interpolated between (``_Coarse``). Joint limits:
every step is clipped into them (projected Gauss-Newton). Jacobians are geometric (``robot.jacobians``).
Last, where the correction would make a joint or the root's rotation step by more than ``max_joint_step``
between frames (a hand pushed out of the hip in the one frame it passes it), it is low-passed there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import g1
from ikmr_cli.robot.balance import BalanceConfig, root_shifts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.jacobians import closest_points, hinge_axes, point_jacobian, rotate, separation_jacobian
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.temporal import smooth_clips, steady_joints, steady_turn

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
    clearance_swing: float = 0.05  # m: 2 cm over the checker's 3 cm contact band
    swing_lift: tuple[float, float] = (0.035, 0.065)  # m, ankle target height over which the swing row's weight
    # ramps 0 -> 1: from the G1's standing ankle height (3.45 cm, a foot at rest is left alone) to 3 cm above
    collision: float = 100.0  # per m^2 of a capsule pair's overlap (beyond the clearance)
    clearance: float = 0.01  # m
    activation: float = 0.03  # m: a pair's row is live from this far outside the clearance (see _linearise)
    smooth_frames: float = 2.0  # Gaussian std (frames) of each step's update over time; 0: off
    goal_smooth: float = 2.0  # Gaussian std (frames) of the key targets over time (mocap jitter); 0: off
    contact_ramp_frames: float = 2.0  # Gaussian std (frames) of the stance weights' rise and fall
    sharp_iterations: int = 1  # the last steps are not smoothed (so that short collisions are resolved)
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


@dataclass(frozen=True)
class _Group:
    """Key bodies and sole points moved by one chain's joints (a leg, an arm with the waist): their rows
    touch only the root's six columns and ``joints``, so their J^T J is formed on those alone."""

    keys: torch.Tensor  # (K,) rows of the live key bodies
    soles: torch.Tensor  # (S,) rows of the sole points
    joints: torch.Tensor  # (J,) joint indices
    columns: torch.Tensor  # (6 + J,) variables
    entries: torch.Tensor  # ((6 + J)^2,) flat indices of their block in the (V, V) normal matrix


def _groups(s: _Structure, key_body: torch.Tensor) -> list[_Group]:
    """Every key body and sole point in the group of the first chain (largest first) whose joints include
    all that move it (the pelvis, moved by none, joins the first)."""
    points = [("key", i, int(b)) for i, b in enumerate(key_body)] + [("sole", i, int(b))
                                                                      for i, b in enumerate(s.sole_body)]
    support = {b: frozenset(np.flatnonzero(s.moves[b].cpu().numpy())) for _, _, b in points}
    members: dict[frozenset, dict[str, list[int]]] = {}
    for kind, i, b in sorted(points, key=lambda x: -len(support[x[2]])):
        home = next((g for g in members if support[b] <= g), support[b])
        members.setdefault(home, {"key": [], "sole": []})[kind].append(i)
    device = key_body.device
    groups = []
    for joints, rows in members.items():
        cols = np.r_[np.arange(6), 6 + np.array(sorted(joints), dtype=int)]
        groups.append(_Group(*(torch.as_tensor(np.array(x, dtype=int), device=device) for x in (
            rows["key"], rows["sole"], sorted(joints), cols, (cols[:, None] * NUM_VARS + cols[None, :]).ravel()))))
    return groups


@dataclass(frozen=True)
class _Coarse:
    """Every ``stride``-th frame of each clip (and its last): where the smoothed steps are solved. A step
    low-passed over ``smooth_frames`` has nothing finer than that grid, so the frames between take the
    linear interpolation of their neighbours' steps."""

    frames: torch.Tensor  # (M,) the frames solved
    left: torch.Tensor  # (N,) each frame's solved neighbour at or before it (a row of ``frames``)
    right: torch.Tensor  # (N,) and at or after it
    frac: torch.Tensor  # (N, 1) the way from left to right

    @staticmethod
    def of(lengths: Sequence[int], stride: int, device: torch.device) -> _Coarse:
        frames, left, right, frac = [], [], [], []
        start = solved = 0  # the clip's first frame, and its first row of ``frames``
        for n in lengths:
            grid = np.unique(np.r_[np.arange(0, n, stride), n - 1])
            at = np.arange(n)
            hi = np.searchsorted(grid, at)  # the first grid frame at or after each frame
            lo = np.where(grid[hi] == at, hi, hi - 1)
            frames.append(start + grid)
            left.append(solved + lo)
            right.append(solved + hi)
            frac.append((at - grid[lo]) / np.maximum(grid[hi] - grid[lo], 1))
            start, solved = start + n, solved + len(grid)
        cat = lambda x: torch.as_tensor(np.concatenate(x), device=device)  # noqa: E731
        return _Coarse(cat(frames), cat(left), cat(right), cat(frac)[:, None])

    def pick(self, x: torch.Tensor) -> torch.Tensor:
        return x.index_select(0, self.frames)

    def spread(self, x: torch.Tensor) -> torch.Tensor:
        """Values (M, ...) on the solved frames -> (N, ...) on every frame."""
        return torch.lerp(x.index_select(0, self.left), x.index_select(0, self.right), self.frac.to(x.dtype))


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
    net_quat = np.concatenate([m.root_quat for m in motions])
    quat = t(net_quat)
    net_dof = np.concatenate([m.dof_pos for m in motions])
    dof = t(net_dof)
    goals = smooth_clips(np.concatenate(targets), lengths, cfg.goal_smooth)
    goal = t(goals)
    # A swing sole is kept above the floor where the human's own foot is clearly up (its ankle target).
    ankles = [list(key_names).index(k) for k in ("left_ankle", "right_ankle")]
    lo, hi = cfg.swing_lift
    lifted = t(np.clip((goals[:, ankles, 2] - lo) / (hi - lo), 0.0, 1.0))  # (N, 2)
    # Stance weights ramp in and out over a few frames, so a foot is not pulled flat in one frame.
    contact = np.concatenate(contacts)
    planted = contact.astype(bool)  # what balance judges single support by
    stance = t(smooth_clips(contact.astype(np.float64), lengths, cfg.contact_ramp_frames))
    live = [i for i, k in enumerate(key_names) if cfg.key_weights.get(k, 0.0) > 0]
    goal = goal[:, live]
    share = t([0.0 if "ankle" in key_names[i] else 0.5 if "knee" in key_names[i] else 1.0 for i in live])
    weight = torch.sqrt(t([cfg.key_weights[key_names[i]] for i in live]))
    key_body = torch.as_tensor([kin.body_index(g1.KEY_BODIES[key_names[i]]) for i in live], dtype=torch.long,
                               device=kin.device)
    groups = _groups(s, key_body)
    coarse = _Coarse.of(lengths, cfg.coarse_stride, kin.device) if cfg.coarse_stride > 1 else None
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
            smoothed = it < cfg.iterations - cfg.sharp_iterations
            sub = coarse if smoothed else None
            pick = sub.pick if sub is not None else (lambda x: x)
            hess, grad = _normal_equations(pick(root), (pick(fk[0]), pick(fk[1])), pick(goal), pick(stance),
                                           pick(lifted), weight, key_body, groups, s, cfg)
            hess = hess + torch.diag_embed(prior + cfg.damping)
            grad = grad + prior * pick(total)
            step = -torch.cholesky_solve(grad[..., None], torch.linalg.cholesky_ex(hess)[0])[..., 0]
            step = sub.spread(step) if sub is not None else step
            # A trust region on the arms: no arm joint moves more than max_arm_step (rad) in a step,
            # so that a capsule pair live in one frame and not in the next cannot make a jump there.
            step = torch.maximum(torch.minimum(step, reach), -reach)
            if smoothed:
                step = t(smooth_clips(step.cpu().numpy(), lengths, cfg.smooth_frames))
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
    change = steady_joints(dof.cpu().double().numpy() - net_dof, net_dof, lengths, cfg.max_change_step,
                           cfg.max_joint_step)
    dof = torch.minimum(torch.maximum(t(net_dof + change), lower), upper)
    quat = t(steady_turn(quat.cpu().double().numpy(), net_quat, lengths, cfg.max_joint_step))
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


def _normal_equations(root, fk, goal, planted, lifted, weight, key_body, groups: list[_Group], s: _Structure,
                      cfg: RefineConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """J^T J (N, V, V) and J^T r (N, V) of the weighted residuals at the current pose (V = NUM_VARS). Key
    and sole rows are formed per ``_Group`` on its own columns; the live capsule pairs (any columns) are
    packed into as many dense rows per frame as the busiest frame has, the rest zero."""
    pos, bq = fk  # FK of the pose (positions (N, B, 3), wxyz quaternions)
    rot = tf.quaternion_to_matrix(bq)  # (N, B, 3, 3)
    axes, moment = hinge_axes(pos, rot, s.joint_body, s.axis)  # (N, J, 3) world joint axes, a x o
    n = len(root)
    hess = root.new_zeros(n, NUM_VARS * NUM_VARS)
    grad = root.new_zeros(n, NUM_VARS)
    # Key bodies toward their targets; planted soles on the floor (every sole point's lowest height to 0:
    # the foot flat on z = 0); swing soles above the clearance (a foot skimming the floor would drag: a
    # one-sided row). Each sole row is scaled by the square root of its weight.
    p = pos.index_select(1, key_body)
    key_res = weight[:, None] * (p - goal)  # (N, K, 3)
    point = pos.index_select(1, s.sole_body) + rotate(rot.index_select(1, s.sole_body), s.sole_local)  # (N, S, 3)
    height = point[..., 2] - s.sole_radius
    stance = planted.index_select(1, s.sole_side)
    swing = cfg.swing * (1.0 - stance) * lifted.index_select(1, s.sole_side) * (height < cfg.clearance_swing)
    w = torch.sqrt(cfg.sole * stance + swing)  # (N, S)
    sole_res = (cfg.sole * stance * height + swing * (height - cfg.clearance_swing)) / w.clamp_min(1e-12)
    for g in groups:
        frame = (root, axes.index_select(1, g.joints), moment.index_select(1, g.joints), s.moves[:, g.joints])
        jac = torch.cat([point_jacobian(p.index_select(1, g.keys), key_body[g.keys], *frame,
                                         weight[g.keys]).flatten(1, 2),
                         point_jacobian(point.index_select(1, g.soles), s.sole_body[g.soles], *frame,
                                         w.index_select(1, g.soles), rows=(2,))[:, :, 0]], dim=1)
        res = torch.cat([key_res.index_select(1, g.keys).flatten(1), sole_res.index_select(1, g.soles)], dim=1)
        jac_t = jac.transpose(1, 2)
        hess.index_add_(1, g.entries, (jac_t @ jac).flatten(1))
        grad.index_add_(1, g.columns, (jac_t @ res[..., None])[..., 0])
    hess = hess.view(n, NUM_VARS, NUM_VARS)
    # Capsule pairs apart: overlap beyond the clearance along the line between the closest points.
    body = s.geom_body
    ends = pos.index_select(1, body)[:, :, None] + rotate(rot.index_select(1, body)[:, :, None], s.geom_ends)
    a, b = s.pairs[:, 0], s.pairs[:, 1]  # ends: (N, G, 2, 3)
    first, second = ends.index_select(1, a), ends.index_select(1, b)
    c1, c2 = closest_points(first[:, :, 0], first[:, :, 1], second[:, :, 0], second[:, :, 1])
    gap = c1 - c2
    dist = torch.linalg.vector_norm(gap, dim=-1).clamp_min(1e-9)
    overlap = s.geom_radius[a] + s.geom_radius[b] + cfg.clearance - dist  # (N, P)
    # A row is live slightly outside the clearance too, with a zero residual: there it only resists
    # motion along the normal, so the prior cannot pull a pair just pushed apart straight back in (a
    # hinge that switched off outside would make the steps oscillate).
    f, k = torch.nonzero(overlap > -cfg.activation, as_tuple=True)  # sorted by frame
    if len(f):
        normal = gap[f, k] / dist[f, k, None]
        rows = separation_jacobian(c1[f, k], c2[f, k], body[a[k]], body[b[k]], normal, root.index_select(0, f),
                                   axes.index_select(0, f), moment.index_select(0, f), s.moves)
        count = torch.bincount(f, minlength=n)
        slot = torch.arange(len(f), device=f.device) - (torch.cumsum(count, 0) - count)[f]
        scale = np.sqrt(cfg.collision)
        jac = rows.new_zeros(n, int(count.max()), NUM_VARS)
        res = rows.new_zeros(n, jac.shape[1])
        jac[f, slot] = -scale * rows
        res[f, slot] = scale * overlap[f, k].clamp_min(0.0)
        jac_t = jac.transpose(1, 2)
        hess = hess + jac_t @ jac
        grad = grad + (jac_t @ res[..., None])[..., 0]
    return hess, grad
