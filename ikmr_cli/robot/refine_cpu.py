"""The refinement's Gauss-Newton steps on CPU: ``robot.refine``'s torch loop with its FK and its per-frame
linearise-and-solve in compiled kernels (``robot.kernels``, ``robot.step_kernel``), float64, numpy in between.

Every operation is either per frame (the kernels, element-wise numpy, ``scipy`` rotations) or per clip
(``robot.temporal`` filters, ``robot.balance``'s banded solves), so a clip's result is the same bytes
whether it is refined alone or beside other clips.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import g1, kernels, step_kernel
from ikmr_cli.robot.balance import root_shifts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine_setup import (
    Problem,
    RefineConfig,
    Structure,
    arm_reach,
    sharp_diagonal,
    sharp_share,
    step_prior,
)
from ikmr_cli.robot.temporal import coarse_grid, kept_sharp, smooth_clips


@dataclass(frozen=True)
class _Arrays:
    """The chain, capsules and soles as the kernels take them (numpy, int64 and float64)."""

    fk: tuple[np.ndarray, ...]  # per body: parent, joint (-1: fixed), offset, offset rotation, and that
    # rotation times the hinge's axis (``kernels.forward``)
    step: tuple[np.ndarray, ...]  # ``step_kernel.steps``' structure arguments, in its order after ``prior``


def _ordered_columns(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of a 0/1 matrix (R, J), its nonzero columns ascending, padded with 0, and their count."""
    count = rows.sum(1).astype(np.int64)
    cols = np.zeros((len(rows), max(int(count.max(initial=0)), 1)), dtype=np.int64)
    for r, row in enumerate(rows):
        cols[r, :count[r]] = np.flatnonzero(row)
    return cols, count


@lru_cache(maxsize=8)
def _arrays(kin: G1Kinematics, s: Structure) -> _Arrays:
    model = g1.load_mj_model(kin.spec.xml, scene=False)
    dof_index = {name: i for i, name in enumerate(kin.spec.joint_names)}
    bodies = range(1, model.nbody)  # kinematics body index = MuJoCo body id - 1
    joint = [model.body_jntadr[b] if b > 1 and model.body_jntnum[b] else -1 for b in bodies]
    off = torch.tensor(model.body_quat[1:], dtype=torch.float64)
    axis = torch.tensor(np.array([model.jnt_axis[j] if j >= 0 else np.zeros(3) for j in joint]),
                        dtype=torch.float64)
    fk = (np.array([model.body_parentid[b] - 1 for b in bodies], dtype=np.int64),
          np.array([dof_index[model.joint(j).name] if j >= 0 else -1 for j in joint], dtype=np.int64),
          np.array(model.body_pos[1:], dtype=np.float64), off.numpy(),
          tf.quaternion_raw_multiply(off, torch.nn.functional.pad(axis, (1, 0))).numpy())
    moves = s.moves.cpu().numpy() > 0
    chain, chain_count = _ordered_columns(moves)
    geom_body, pairs = s.geom_body.cpu().numpy(), s.pairs.cpu().numpy()
    first, second = moves[geom_body[pairs[:, 0]]], moves[geom_body[pairs[:, 1]]]
    pair_cols, pair_count = _ordered_columns(first | second)
    take = lambda m: np.take_along_axis(m, pair_cols, 1).astype(np.float64)  # noqa: E731
    f64 = lambda x: np.ascontiguousarray(x.cpu().numpy(), dtype=np.float64)  # noqa: E731
    i64 = lambda x: np.ascontiguousarray(x.cpu().numpy(), dtype=np.int64)  # noqa: E731
    step = (i64(s.joint_body), f64(s.axis), chain, chain_count)
    soles = (i64(s.sole_body), i64(s.sole_side), f64(s.sole_local), f64(s.sole_radius))
    capsules = (i64(s.geom_body), f64(s.geom_ends).reshape(-1, 3), f64(s.geom_radius), i64(s.pairs),
                pair_cols, take(first), take(second), pair_count)
    return _Arrays(fk, (step, soles, capsules))


def forward(kin: G1Kinematics, s: Structure, root: np.ndarray, quat: np.ndarray, dof: np.ndarray,
            frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """FK (``kernels.forward``): body positions (N, B, 3) and rotation matrices (N, B, 3, 3), on the rows of
    ``frames`` only (None: all; the other rows are left unset)."""
    frames = np.arange(len(root), dtype=np.int64) if frames is None else frames
    return kernels.forward(frames, root, quat, dof, *_arrays(kin, s).fk)


def iterate(problem: Problem, kin: G1Kinematics, cfg: RefineConfig,
            s: Structure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``refine._iterate`` on CPU: refined root, quaternion and joints (float64), before the steadying."""
    chain, soles, capsules = _arrays(kin, s).step
    lengths = problem.lengths
    root, quat, dof, goal = (np.array(x, dtype=np.float64) for x in (problem.root, problem.quat, problem.dof,
                                                                      problem.goal))
    stance, lifted = (np.ascontiguousarray(x, dtype=np.float64) for x in (problem.stance, problem.lifted))
    n = len(root)
    grid = coarse_grid(lengths, cfg.coarse_stride) if cfg.coarse_stride > 1 else None
    lower, upper = kin.spec.lower, kin.spec.upper
    prior, reach = step_prior(kin, cfg), arm_reach(kin, cfg)
    damped = prior + sharp_diagonal(kin, cfg)  # a last step's prior on the kernel's diagonal
    weights = np.array([cfg.sole, cfg.swing, cfg.clearance_swing, np.sqrt(cfg.collision), cfg.clearance,
                        cfg.activation, cfg.damping])
    total = np.zeros((n, len(prior)))  # change from the network
    every = np.arange(n, dtype=np.int64)
    fk = None  # FK of the current pose, when already known
    for it in range(cfg.iterations):
        smoothed = it < cfg.iterations - cfg.sharp_iterations
        sub = grid if smoothed else None
        frames = every if sub is None else sub.frames  # the frames solved
        fk = forward(kin, s, root, quat, dof, frames) if fk is None else fk
        # The kernel adds prior + damping to the diagonal and prior times the change to the gradient: a last
        # step's ``sharp_diagonal`` joins the diagonal alone (the change scaled so that the pull stays).
        diag, change = (prior, total) if smoothed else (damped, total * (prior / damped))
        step, deepest = step_kernel.steps(frames, root, *fk, goal, stance, lifted, change, diag, *chain,
                                          problem.key_body, problem.weight, *soles, *capsules, weights)
        if sub is not None:
            step = sub.spread(step)
        # The arms' trust region (``refine._iterate``).
        kernels.clip_rows(step, -reach, reach)
        if smoothed:
            step = smooth_clips(step, lengths, cfg.smooth_frames)
        else:
            step = kept_sharp(step, sharp_share(deepest, stance, lengths, cfg), lengths, cfg.sharp_smooth_frames)
        total += step
        kernels.advance(root, quat, dof, step, lower, upper)
        # Balance only where a step follows: its leg rows are what bring the feet back.
        if cfg.balance is not None and it < min(cfg.balance_passes, cfg.iterations - 1):
            pos, rot = forward(kin, s, root, quat, dof)
            shift = root_shifts(pos, rot, problem.planted, lengths, problem.fps, kin, cfg.balance)
            kernels.shift_pose(root, pos, goal, problem.share, shift)
            fk = (pos, rot)
        else:
            fk = None
    return root, quat, dof
