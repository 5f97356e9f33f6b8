"""Compiled per-frame kernels of the refinement on CPU (numba): forward kinematics and one Gauss-Newton step.

The mathematics is that of the torch path (``robot.refine``, ``robot.jacobians``, ``robot.fk``), written
as loops over one frame at a time in float64, so that a frame's result never depends on the frames
beside it (no batched reductions, no vector-width tails): a clip refined alone or beside others gives the
same bytes. The structure is used instead of padding: each row of the Jacobian is formed on its nonzero
columns only (the root's and those of the joints that move its body), only the capsule pairs within their
activation distance make rows, and J^T W J is accumulated on the upper triangle, factorised in place by a
right-looking Cholesky (contiguous updates) and solved.

Variables per frame: root translation (3), root rotation (world axis-angle, 3), the joints (J).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
# Helpers are inlined and take whole arrays with indices: a call or an array view per row would cost a
# reference count update each (more than the row's arithmetic).
_INLINE = {**_JIT, "inline": "always"}


@njit(**_INLINE)
def _quat_matrix(w: float, x: float, y: float, z: float, out: np.ndarray, f: int, b: int) -> None:
    """The rotation matrix of the quaternion (w, x, y, z), scaled to unit length, into ``out[f, b]``."""
    two = 2.0 / (w * w + x * x + y * y + z * z)
    out[f, b, 0, 0] = 1.0 - two * (y * y + z * z)
    out[f, b, 0, 1] = two * (x * y - z * w)
    out[f, b, 0, 2] = two * (x * z + y * w)
    out[f, b, 1, 0] = two * (x * y + z * w)
    out[f, b, 1, 1] = 1.0 - two * (x * x + z * z)
    out[f, b, 1, 2] = two * (y * z - x * w)
    out[f, b, 2, 0] = two * (x * z - y * w)
    out[f, b, 2, 1] = two * (y * z + x * w)
    out[f, b, 2, 2] = 1.0 - two * (x * x + y * y)


@njit(**_JIT)
def forward(root: np.ndarray, quat: np.ndarray, dof: np.ndarray, parent: np.ndarray, dof_of: np.ndarray,
            off_pos: np.ndarray, off_quat: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body positions (N, B, 3) and rotation matrices (N, B, 3, 3) of root poses (N, 3), (N, 4) wxyz and
    joints (N, J): body b hangs on ``parent[b]`` at ``off_pos[b]`` turned by ``off_quat[b]`` and then by
    its hinge (``dof_of[b]``, -1: fixed) about ``axis[b]`` (body 0 is the root)."""
    n, nb = root.shape[0], parent.shape[0]
    pos = np.empty((n, nb, 3))
    rot = np.empty((n, nb, 3, 3))
    q = np.empty((nb, 4))
    for f in range(n):
        norm = math.sqrt(quat[f, 0] ** 2 + quat[f, 1] ** 2 + quat[f, 2] ** 2 + quat[f, 3] ** 2)
        for i in range(4):
            q[0, i] = quat[f, i] / norm
        for i in range(3):
            pos[f, 0, i] = root[f, i]
        _quat_matrix(q[0, 0], q[0, 1], q[0, 2], q[0, 3], rot, f, 0)
        for b in range(1, nb):
            p = parent[b]
            for i in range(3):
                pos[f, b, i] = pos[f, p, i] + (rot[f, p, i, 0] * off_pos[b, 0] + rot[f, p, i, 1] * off_pos[b, 1]
                                               + rot[f, p, i, 2] * off_pos[b, 2])
            aw, ax, ay, az = q[p, 0], q[p, 1], q[p, 2], q[p, 3]
            bw, bx, by, bz = off_quat[b, 0], off_quat[b, 1], off_quat[b, 2], off_quat[b, 3]
            w = aw * bw - ax * bx - ay * by - az * bz
            x = aw * bx + ax * bw + ay * bz - az * by
            y = aw * by - ax * bz + ay * bw + az * bx
            z = aw * bz + ax * by - ay * bx + az * bw
            d = dof_of[b]
            if d >= 0:
                half = 0.5 * dof[f, d]
                c, s = math.cos(half), math.sin(half)
                hx, hy, hz = s * axis[b, 0], s * axis[b, 1], s * axis[b, 2]
                w, x, y, z = (w * c - x * hx - y * hy - z * hz, w * hx + x * c + y * hz - z * hy,
                              w * hy - x * hz + y * c + z * hx, w * hz + x * hy - y * hx + z * c)
            q[b, 0], q[b, 1], q[b, 2], q[b, 3] = w, x, y, z
            _quat_matrix(w, x, y, z, rot, f, b)
    return pos, rot


@njit(**_INLINE)
def _accumulate(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, vals: np.ndarray, m: int,
                res: float) -> None:
    """J^T J and J^T r of one row (``vals`` on the ascending columns ``cols``, m of them): upper triangle."""
    for a in range(m):
        va = vals[a]
        if va == 0.0:
            continue
        ca = cols[a]
        grad[ca] += va * res
        for b in range(a, m):
            hess[ca, cols[b]] += va * vals[b]


@njit(**_INLINE)
def _cholesky_solve(hess: np.ndarray, grad: np.ndarray, out: np.ndarray, row: int) -> None:
    """out[row] = -hess^-1 grad for the symmetric positive definite ``hess`` given by its upper triangle
    (overwritten by the factor U, hess = U^T U; right-looking, so every update is a contiguous row)."""
    v = grad.shape[0]
    for k in range(v):
        d = math.sqrt(hess[k, k])
        hess[k, k] = d
        inv = 1.0 / d
        for j in range(k + 1, v):
            hess[k, j] *= inv
        for j in range(k + 1, v):
            u = hess[k, j]
            if u != 0.0:
                for i in range(j, v):
                    hess[j, i] -= u * hess[k, i]
    for k in range(v):  # U^T y = grad
        y = grad[k] / hess[k, k]
        out[row, k] = y
        for i in range(k + 1, v):
            grad[i] -= y * hess[k, i]
    for k in range(v - 1, -1, -1):  # U x = y
        acc = out[row, k]
        for i in range(k + 1, v):
            acc -= hess[k, i] * out[row, i]
        out[row, k] = acc / hess[k, k]
    for k in range(v):
        out[row, k] = -out[row, k]


@njit(**_INLINE)
def _closest(ends: np.ndarray, g1: int, g2: int, c1: np.ndarray, c2: np.ndarray) -> None:
    """Closest points c1, c2 (3,) of the segments ``ends[g1]`` and ``ends[g2]`` (``jacobians.closest_points``)."""
    a = e = b = c = f = 0.0
    for i in range(3):
        d1, d2, r = ends[g1, 1, i] - ends[g1, 0, i], ends[g2, 1, i] - ends[g2, 0, i], ends[g1, 0, i] - ends[g2, 0, i]
        a += d1 * d1
        e += d2 * d2
        b += d1 * d2
        c += d1 * r
        f += d2 * r
    a, e = max(a, 1e-12), max(e, 1e-12)
    s = min(max((b * f - c * e) / max(a * e - b * b, 1e-12), 0.0), 1.0)
    t = min(max((b * s + f) / e, 0.0), 1.0)
    s = min(max((b * t - c) / a, 0.0), 1.0)
    for i in range(3):
        c1[i] = ends[g1, 0, i] + s * (ends[g1, 1, i] - ends[g1, 0, i])
        c2[i] = ends[g2, 0, i] + t * (ends[g2, 1, i] - ends[g2, 0, i])


@njit(**_INLINE)
def _point_row(i: int, p: np.ndarray, root: np.ndarray, f: int, axes: np.ndarray, moment: np.ndarray,
               chain: np.ndarray, b: int, count: int, scale: float, cols: np.ndarray, vals: np.ndarray) -> int:
    """Row of d p_i / dx times ``scale`` for a point p (3,) on body b (moved by the ``count`` joints
    ``chain[b]``), root ``root[f]``: the root's columns, then a x p - a x o of each joint; returns the number
    of columns."""
    j, k = (i + 1) % 3, (i + 2) % 3
    for c in range(6):
        cols[c] = c
        vals[c] = 0.0
    vals[i] = scale
    vals[3 + j] = (p[k] - root[f, k]) * scale
    vals[3 + k] = -(p[j] - root[f, j]) * scale
    for c in range(count):
        jj = chain[b, c]
        cols[6 + c] = 6 + jj
        vals[6 + c] = (axes[jj, j] * p[k] - axes[jj, k] * p[j] - moment[jj, i]) * scale
    return 6 + count


@njit(**_JIT)
def steps(frames: np.ndarray, root: np.ndarray, pos: np.ndarray, rot: np.ndarray, goal: np.ndarray,
          stance: np.ndarray, lifted: np.ndarray, total: np.ndarray, prior: np.ndarray,
          joint_body: np.ndarray, axis: np.ndarray, chain: np.ndarray, chain_count: np.ndarray,
          key_body: np.ndarray, key_weight: np.ndarray, sole_body: np.ndarray, sole_side: np.ndarray,
          sole_local: np.ndarray, sole_radius: np.ndarray, geom_body: np.ndarray, geom_ends: np.ndarray,
          geom_radius: np.ndarray, pairs: np.ndarray, pair_cols: np.ndarray, pair_one: np.ndarray,
          pair_two: np.ndarray, pair_count: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Gauss-Newton steps (M, V) on the ``frames`` (M,) of the pose (root (N, 3), FK ``pos``, ``rot``):
    the normal equations of ``refine._normal_equations`` plus the prior (``prior`` per variable times the
    change ``total`` so far, and ``prior`` + damping on the diagonal), solved per frame.

    ``weights``: sole, swing, clearance_swing, sqrt(collision), clearance, activation, damping."""
    sole_w, swing_w, clear_swing, scale, clearance, activation, damping = (
        weights[0], weights[1], weights[2], weights[3], weights[4], weights[5], weights[6])
    nj, nv = joint_body.shape[0], prior.shape[0]
    out = np.empty((frames.shape[0], nv))
    hess = np.empty((nv, nv))
    grad = np.empty(nv)
    axes = np.empty((nj, 3))
    moment = np.empty((nj, 3))
    cols = np.empty(nv, dtype=np.int64)
    vals = np.empty(nv)
    ends = np.empty((geom_body.shape[0], 2, 3))
    point = np.empty(3)
    c1, c2, n = np.empty(3), np.empty(3), np.empty(3)
    for row in range(frames.shape[0]):
        f = frames[row]
        hess[:] = 0.0
        grad[:] = 0.0
        for jj in range(nj):
            b = joint_body[jj]
            for i in range(3):
                axes[jj, i] = rot[f, b, i, 0] * axis[jj, 0] + rot[f, b, i, 1] * axis[jj, 1] + rot[f, b, i, 2] * axis[jj, 2]
            ox, oy, oz = pos[f, b, 0], pos[f, b, 1], pos[f, b, 2]
            moment[jj, 0] = axes[jj, 1] * oz - axes[jj, 2] * oy
            moment[jj, 1] = axes[jj, 2] * ox - axes[jj, 0] * oz
            moment[jj, 2] = axes[jj, 0] * oy - axes[jj, 1] * ox
        # Key bodies toward their targets.
        for k in range(key_body.shape[0]):
            b = key_body[k]
            w = key_weight[k]
            for i in range(3):
                point[i] = pos[f, b, i]
            for i in range(3):
                m = _point_row(i, point, root, f, axes, moment, chain, b, chain_count[b], w, cols, vals)
                _accumulate(hess, grad, cols, vals, m, w * (pos[f, b, i] - goal[f, k, i]))
        # Stance soles flat on the floor, swing soles above the clearance (their heights only).
        for s in range(sole_body.shape[0]):
            b = sole_body[s]
            for i in range(3):
                point[i] = pos[f, b, i] + (rot[f, b, i, 0] * sole_local[s, 0] + rot[f, b, i, 1] * sole_local[s, 1]
                                           + rot[f, b, i, 2] * sole_local[s, 2])
            height = point[2] - sole_radius[s]
            st = stance[f, sole_side[s]]
            sw = swing_w * (1.0 - st) * lifted[f, sole_side[s]] * (1.0 if height < clear_swing else 0.0)
            w = math.sqrt(sole_w * st + sw)
            if w == 0.0:
                continue
            res = (sole_w * st * height + sw * (height - clear_swing)) / max(w, 1e-12)
            m = _point_row(2, point, root, f, axes, moment, chain, b, chain_count[b], w, cols, vals)
            _accumulate(hess, grad, cols, vals, m, res)
        # Capsule pairs apart (live from ``activation`` outside the clearance, zero residual there).
        for g in range(geom_body.shape[0]):
            b = geom_body[g]
            for e in range(2):
                for i in range(3):
                    ends[g, e, i] = pos[f, b, i] + (rot[f, b, i, 0] * geom_ends[g, e, 0] + rot[f, b, i, 1]
                                                    * geom_ends[g, e, 1] + rot[f, b, i, 2] * geom_ends[g, e, 2])
        for p in range(pairs.shape[0]):
            ga, gb = pairs[p, 0], pairs[p, 1]
            _closest(ends, ga, gb, c1, c2)
            dist = math.sqrt((c1[0] - c2[0]) ** 2 + (c1[1] - c2[1]) ** 2 + (c1[2] - c2[2]) ** 2)
            dist = max(dist, 1e-9)
            overlap = geom_radius[ga] + geom_radius[gb] + clearance - dist
            if not overlap > -activation:
                continue
            for i in range(3):
                n[i] = (c1[i] - c2[i]) / dist
            d0, d1, d2 = c1[0] - c2[0], c1[1] - c2[1], c1[2] - c2[2]
            # Rotation columns: (p1 - p2) x n; joint columns: a . (one p1 x n - two p2 x n) - n . (a x o) (one - two).
            cols[0], cols[1], cols[2] = 3, 4, 5
            vals[0] = -scale * (d1 * n[2] - d2 * n[1])
            vals[1] = -scale * (d2 * n[0] - d0 * n[2])
            vals[2] = -scale * (d0 * n[1] - d1 * n[0])
            x1 = (c1[1] * n[2] - c1[2] * n[1], c1[2] * n[0] - c1[0] * n[2], c1[0] * n[1] - c1[1] * n[0])
            x2 = (c2[1] * n[2] - c2[2] * n[1], c2[2] * n[0] - c2[0] * n[2], c2[0] * n[1] - c2[1] * n[0])
            for c in range(pair_count[p]):
                jj = pair_cols[p, c]
                one, two = pair_one[p, c], pair_two[p, c]
                arm = 0.0
                for i in range(3):
                    arm += axes[jj, i] * (x1[i] * one - x2[i] * two)
                nm = n[0] * moment[jj, 0] + n[1] * moment[jj, 1] + n[2] * moment[jj, 2]
                cols[3 + c] = 6 + jj
                vals[3 + c] = -scale * (arm - nm * (one - two))
            _accumulate(hess, grad, cols, vals, 3 + pair_count[p], scale * max(overlap, 0.0))
        for c in range(nv):
            hess[c, c] += prior[c] + damping
            grad[c] += prior[c] * total[f, c]
        _cholesky_solve(hess, grad, out, row)
    return out
