"""Batched refinement of the network's output: a few Gauss-Newton steps on every frame at once.

The network's pose is a good start but a few centimetres off the targets the IK teacher tracks, its
stance feet are not quite flat on the floor and its hands sometimes pass through the hips. Each step
linearises, per frame, these weighted residuals around the current pose and solves the 35 x 35 normal
equations of the root (translation, rotation) and the 29 joints, for all frames in one batched solve:

- key bodies toward their targets (the scaled human keypoints with planted ankles), each axis's row
  weighted by ``RefineConfig.axis_weights`` where listed (the pelvis's height more than its horizontal
  position: the goals' height comes from the source's standing legs);
- in stance (the human's heel down), every sole point of that foot at floor height: flat on z = 0; while
  only the toes are down (a push-off, a forefoot stance, a toe stand) the sole's front points alone, so
  the heel rises with the ankle's target instead of the whole foot;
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
steps are solved on every ``coarse_stride``-th frame only and interpolated between (``_Coarse``). The
last ``sharp_iterations`` steps are solved on every frame and partly low-passed (``sharp_smooth_frames``;
``refine_setup.sharp_share`` says how much of each is kept as solved): a hand passing through the hip for a
frame is still pushed out, and a standing foot stays put, while jittery targets make the joints jerk less.
Their normal equations also damp the joints' own step (``sharp_damping`` on the diagonal, the prior's pull
unchanged): per frame, the cheapest joints (wrists, waist) would otherwise follow the targets' jitter.
Joint limits: every step is clipped into them (projected Gauss-Newton). Jacobians are geometric (``robot.jacobians``).
Last, where the correction would make a joint or the root's rotation step by more than ``max_joint_step``
between frames (a hand pushed out of the hip in the one frame it passes it), it is low-passed there.

Two paths compute the same steps. On CPU, ``robot.refine_cpu`` with the compiled kernels of
``robot.step_kernel`` and ``robot.kernels`` (float64, frame by frame, rows on their nonzero columns only):
the default there, and a clip's result is the same bytes whether it is refined alone or beside other
clips. The torch path here (batched over all frames, the kinematics' dtype, any device) serves CUDA and
is the reference the compiled path is tested against (``refine(..., compiled=False)``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import refine_cpu
from ikmr_cli.robot.balance import BalanceConfig, root_shifts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.jacobians import closest_points, hinge_axes, point_jacobian, rotate, separation_jacobian
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.refine_setup import (
    NUM_VARS,
    Problem,
    RefineConfig,
    Structure,
    arm_reach,
    problem,
    sharp_diagonal,
    sharp_share,
    step_prior,
    structure,
)
from ikmr_cli.robot.temporal import coarse_grid, kept_sharp, smooth_clips, steady_joints, steady_turn


@dataclass(frozen=True)
class _Group:
    """Key bodies and sole points moved by one chain's joints (a leg, an arm with the waist): their rows
    touch only the root's six columns and ``joints``, so their J^T J is formed on those alone."""

    keys: torch.Tensor  # (K,) rows of the live key bodies
    soles: torch.Tensor  # (S,) rows of the sole points
    joints: torch.Tensor  # (J,) joint indices
    columns: torch.Tensor  # (6 + J,) variables
    entries: torch.Tensor  # ((6 + J)^2,) flat indices of their block in the (V, V) normal matrix


def _groups(s: Structure, key_body: torch.Tensor) -> list[_Group]:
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
    """``temporal.coarse_grid`` as tensors: where the smoothed steps are solved, and their interpolation."""

    frames: torch.Tensor  # (M,) the frames solved
    left: torch.Tensor  # (N,) each frame's solved neighbour at or before it (a row of ``frames``)
    right: torch.Tensor  # (N,) and at or after it
    frac: torch.Tensor  # (N, 1) the way from left to right

    @staticmethod
    def of(lengths: Sequence[int], stride: int, device: torch.device) -> _Coarse:
        grid = coarse_grid(lengths, stride)
        return _Coarse(*(torch.as_tensor(x, device=device) for x in (grid.frames, grid.left, grid.right, grid.frac)))

    def pick(self, x: torch.Tensor) -> torch.Tensor:
        return x.index_select(0, self.frames)

    def spread(self, x: torch.Tensor) -> torch.Tensor:
        """Values (M, ...) on the solved frames -> (N, ...) on every frame."""
        return torch.lerp(x.index_select(0, self.left), x.index_select(0, self.right), self.frac.to(x.dtype))


def refine(motions: Sequence[RobotMotion], targets: Sequence[np.ndarray], contacts: Sequence[np.ndarray],
           key_names: Sequence[str], kin: G1Kinematics, cfg: RefineConfig = RefineConfig(),
           compiled: bool | None = None, toes: Sequence[np.ndarray] | None = None) -> list[RobotMotion]:
    """Refined copies of ``motions`` (one rate): ``targets`` (T, K, 3) per clip for the key bodies
    ``key_names`` (``g1.KEY_BODIES`` keys), ``contacts`` (T, 2) left/right stance per clip (the planted
    feet: the whole sole on the floor) and ``toes`` (T, 2) the feet whose front points stay on it (a heel
    or a toe down; None: ``contacts``).

    ``compiled``: the compiled CPU kernels (``robot.refine_cpu``, float64, each frame on its own: a clip's
    result does not depend on the clips beside it), or the torch path in the kinematics' dtype and device;
    None: compiled where the kinematics are on the CPU."""
    if not motions or cfg.iterations < 1:
        return list(motions)
    clips = problem(motions, targets, contacts, key_names, kin, cfg, toes)
    if compiled is None:
        compiled = kin.device.type == "cpu"
    s = structure(kin)
    root, quat, dof = (refine_cpu.iterate(clips, kin, cfg, s) if compiled
                       else _iterate(clips, kin, cfg, s))
    lengths, lower, upper = clips.lengths, kin.spec.lower, kin.spec.upper
    change = steady_joints(dof - clips.dof, clips.dof, lengths, cfg.max_change_step, cfg.max_joint_step)
    dof = np.minimum(np.maximum(clips.dof + change, lower), upper)
    quat = steady_turn(quat, clips.quat, lengths, cfg.max_joint_step)
    quat = quat * np.where(quat[:, :1] < 0, -1.0, 1.0)
    if not compiled:  # the torch path's results in its own dtype
        root, quat, dof = (kin.tensor(x).cpu().double().numpy() for x in (root, quat, dof))
    bounds = np.cumsum(lengths)[:-1]
    return [replace(m, root_pos=r, root_quat=q, dof_pos=d) for m, r, q, d in
            zip(motions, *(np.split(x, bounds) for x in (root, quat, dof)), strict=True)]


def _iterate(clips: Problem, kin: G1Kinematics, cfg: RefineConfig,
             s: Structure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Gauss-Newton steps in torch (any device, the kinematics' dtype): refined root, quaternion and
    joints (numpy float64), before the temporal steadying."""
    lengths = clips.lengths
    t = kin.tensor
    root, quat, dof, goal, stance, lifted, share, weight = (t(x) for x in (
        clips.root, clips.quat, clips.dof, clips.goal, clips.stance, clips.lifted, clips.share,
        clips.weight))
    key_body = torch.as_tensor(clips.key_body, device=kin.device)
    groups = _groups(s, key_body)
    coarse = _Coarse.of(lengths, cfg.coarse_stride, kin.device) if cfg.coarse_stride > 1 else None
    lower, upper = t(kin.spec.lower), t(kin.spec.upper)
    prior = t(step_prior(kin, cfg))
    diagonal = prior + cfg.damping  # what the smoothed steps add to their normal equations' diagonal
    sharp = diagonal + t(sharp_diagonal(kin, cfg))  # and the last steps
    total = torch.zeros(len(dof), NUM_VARS, dtype=kin.dtype, device=kin.device)  # change from the network
    reach = t(arm_reach(kin, cfg))
    fk = None  # FK of the current pose, when already known
    with torch.no_grad():
        for it in range(cfg.iterations):
            fk = kin.forward(root, quat, dof) if fk is None else fk
            smoothed = it < cfg.iterations - cfg.sharp_iterations
            sub = coarse if smoothed else None
            pick = sub.pick if sub is not None else (lambda x: x)
            hess, grad, deepest = _normal_equations(pick(root), (pick(fk[0]), pick(fk[1])), pick(goal), pick(stance),
                                           pick(lifted), weight, key_body, groups, s, cfg)
            hess = hess + torch.diag_embed(diagonal if smoothed else sharp)
            grad = grad + prior * pick(total)
            step = -torch.cholesky_solve(grad[..., None], torch.linalg.cholesky_ex(hess)[0])[..., 0]
            step = sub.spread(step) if sub is not None else step
            # A trust region on the arms: no arm joint moves more than max_arm_step (rad) in a step,
            # so that a capsule pair live in one frame and not in the next cannot make a jump there.
            step = torch.maximum(torch.minimum(step, reach), -reach)
            if smoothed:
                step = t(smooth_clips(step.cpu().numpy(), lengths, cfg.smooth_frames))
            else:
                keep = sharp_share(deepest.cpu().numpy(), clips.stance, lengths, cfg)
                step = t(kept_sharp(step.cpu().numpy(), keep, lengths, cfg.sharp_smooth_frames))
            total = total + step
            root = root + step[:, :3]
            quat = tf.quaternion_multiply(tf.axis_angle_to_quaternion(step[:, 3:6]), quat)
            dof = torch.minimum(torch.maximum(dof + step[:, 6:], lower), upper)
            # Balance only where a step follows: its leg rows are what bring the feet back.
            if cfg.balance is not None and it < min(cfg.balance_passes, cfg.iterations - 1):
                root, goal, fk = _balanced(root, quat, dof, goal, clips, share, kin, cfg.balance)
            else:
                fk = None
    return tuple(x.cpu().double().numpy() for x in (root, quat, dof))


def _balanced(root, quat, dof, goal, clips: Problem, share, kin, cfg: BalanceConfig):
    """Root and key targets moved by the balance shift (``robot.balance``): the feet stay, the knees go half
    way, the rest of the body all the way; the prior's anchor moves with them. Also the shifted pose's FK
    (a root translation moves every body by it)."""
    pos, bq = kin.forward(root, quat, dof)
    shift = kin.tensor(root_shifts(pos.cpu().double().numpy(), tf.quaternion_to_matrix(bq).cpu().double().numpy(),
                                   clips.planted, clips.lengths, clips.fps, kin, cfg))
    move = torch.nn.functional.pad(shift, (0, 1))  # (N, 3)
    goal = goal.clone()
    goal[..., :2] += share[None, :, None] * shift[:, None]
    return root + move, goal, (pos + move[:, None], bq)


def _normal_equations(root, fk, goal, planted, lifted, weight, key_body, groups: list[_Group], s: Structure,
                      cfg: RefineConfig) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """J^T J (N, V, V) and J^T r (N, V) of the weighted residuals at the current pose (V = NUM_VARS), and
    per frame and variable (N, V) the deepest interpenetration (the clearance not counted) of the live capsule
    pairs whose separation that joint changes (-inf: none). Key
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
    key_res = weight * (p - goal)  # (N, K, 3); weight (K, 3): per axis
    point = pos.index_select(1, s.sole_body) + rotate(rot.index_select(1, s.sole_body), s.sole_local)  # (N, S, 3)
    height = point[..., 2] - s.sole_radius
    stance = planted.index_select(1, s.sole_side)
    swing = cfg.swing * (1.0 - stance) * lifted.index_select(1, s.sole_side % 2) * (height < cfg.clearance_swing)
    w = torch.sqrt(cfg.sole * stance + swing)  # (N, S)
    sole_res = (cfg.sole * stance * height + swing * (height - cfg.clearance_swing)) / w.clamp_min(1e-12)
    for g in groups:
        frame = (root, axes.index_select(1, g.joints), moment.index_select(1, g.joints), s.moves[:, g.joints])
        jac = torch.cat([(point_jacobian(p.index_select(1, g.keys), key_body[g.keys], *frame)
                          * weight[g.keys][..., None]).flatten(1, 2),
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
    live = overlap > -cfg.activation
    f, k = torch.nonzero(live, as_tuple=True)  # sorted by frame
    deepest = overlap.new_full((n, NUM_VARS), -torch.inf)
    if len(f):
        apart = s.moves[body[a[k]]] != s.moves[body[b[k]]]  # (L, J): the joints moving one body of the pair
        depth = torch.where(apart, overlap[f, k, None] - cfg.clearance, -torch.inf)
        deepest[:, 6:].scatter_reduce_(0, f[:, None].expand_as(depth), depth, "amax")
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
    return hess, grad, deepest
