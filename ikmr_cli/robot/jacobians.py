"""Geometric Jacobians and closest points for the batched refinement (torch, any device).

A point p on a body moved by hinge j (world axis a through o) moves a x (p - o) per radian of that hinge;
a root rotation w moves it w x (p - r) about the root r, a root translation by itself. A contraction
along a direction n is then n . (a x (p - o)) = a . (p x n) - n . (a x o): two small contractions per
frame. Everything is element-wise over (frames, points, joints): tiny batched matmuls are slow on CPU.
"""

from __future__ import annotations

import torch


def rotate(rot: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) applied to vectors (..., 3), element-wise (tiny batched matmuls are slow)."""
    return (rot * v[..., None, :]).sum(-1)


def hinge_axes(pos: torch.Tensor, rot: torch.Tensor, joint_body: torch.Tensor,
               axis: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World axes a (N, J, 3) of the hinges on ``joint_body`` (J,) (local ``axis`` (J, 3)) and their moments
    a x o (N, J, 3), from FK body positions (N, B, 3) and rotation matrices (N, B, 3, 3)."""
    axes = rotate(rot.index_select(1, joint_body), axis)
    return axes, torch.linalg.cross(axes, pos.index_select(1, joint_body))


def point_jacobian(p: torch.Tensor, body: torch.Tensor, root: torch.Tensor, axes: torch.Tensor,
                    moment: torch.Tensor, moves: torch.Tensor, scale: torch.Tensor | None = None,
                    rows: tuple[int, ...] = (0, 1, 2)) -> torch.Tensor:
    """d p_i / dx (N, P, len(rows), 6 + J) of world points p (N, P, 3) fixed on ``body`` (P,), for the
    coordinates i in ``rows`` (the soles need only their height), times ``scale`` ((N, P) or (P,)) if
    given. The joint columns are those of ``axes`` and ``moment`` (N, J, 3) and ``moves`` (B, J): all
    joints, or the few that can move these points (the refinement groups its points by chain)."""
    n, m = p.shape[:2]
    jac = p.new_empty(n, m, len(rows), 6 + axes.shape[1])
    v = p - root[:, None]
    each = p.new_ones(n, m) if scale is None else scale.expand(n, m)
    mask = moves[body] * each[..., None]  # (N, P, J)
    for r, i in enumerate(rows):
        j, k = (i + 1) % 3, (i + 2) % 3
        jac[:, :, r, :3] = 0.0
        jac[:, :, r, i] = each
        # Rotation columns: (e_c x v)_i, i.e. v_k for c = j and -v_j for c = k.
        jac[:, :, r, 3 + i], jac[:, :, r, 3 + j], jac[:, :, r, 3 + k] = 0.0, v[..., k] * each, -v[..., j] * each
        # Joint columns: (a x p - a x o)_i, zero where the joint does not move the point's body.
        jac[:, :, r, 6:] = (axes[:, None, :, j] * p[..., k, None] - axes[:, None, :, k] * p[..., j, None]
                            - moment[:, None, :, i]) * mask
    return jac


def separation_jacobian(p1: torch.Tensor, p2: torch.Tensor, body1: torch.Tensor, body2: torch.Tensor, n: torch.Tensor,
                root: torch.Tensor, axes: torch.Tensor, moment: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
    """d(n . (p1 - p2))/dx (L, 6 + J) of L pairs of world points p1, p2 (L, 3) on bodies ``body1``,
    ``body2`` (L,) along n (L, 3); ``root``, ``axes`` and ``moment`` are those of each pair's frame (L, ...).
    A hinge moves p by a x (p - o), and n . (a x (p - o)) = a . (p x n) - n . (a x o)."""
    one, two = moves[body1], moves[body2]  # (L, J)
    rot = torch.linalg.cross(p1 - p2, n)  # n . (w x (p1 - p2)) = w . ((p1 - p2) x n)
    arm = torch.linalg.cross(p1, n)[:, None] * one[..., None] - torch.linalg.cross(p2, n)[:, None] * two[..., None]
    dof = (axes * arm).sum(-1) - (n[:, None] * moment).sum(-1) * (one - two)
    return torch.cat([torch.zeros_like(n), rot, dof], dim=-1)


def closest_points(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest points of segments p1-q1 and p2-q2 (…, 3) (a degenerate segment is its point)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1).clamp_min(1e-12), (d2 * d2).sum(-1).clamp_min(1e-12)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    s = ((b * f - c * e) / (a * e - b * b).clamp_min(1e-12)).clamp(0, 1)
    t = ((b * s + f) / e).clamp(0, 1)
    s = ((b * t - c) / a).clamp(0, 1)
    return p1 + s[..., None] * d1, p2 + t[..., None] * d2
