"""The refinement's Gauss-Newton step on CPU, compiled (numba): the normal equations of each frame and
their solve.

The mathematics is that of the torch path (``refine._normal_equations``, ``robot.jacobians``), in float64,
every frame's arithmetic its own (four frames side by side in vector lanes for the key-body and sole rows'
updates and the Cholesky, each lane as it would alone; the capsule rows frame by frame), so a clip
refined alone or beside others gives the same bytes. The structure is used
instead of padding: each row of the Jacobian is formed on its nonzero columns only (the root's and those
of the joints that move its body), a key body's three rows and a foot's sole rows (through their
moments) go in as one update, only the capsule pairs within their activation distance make rows (far
ones are skipped on their centres before any closest point), and J^T W J is accumulated on the upper
triangle with the joints ordered before the root (the factor keeps the zeros between uncoupled chains),
factorised in place by a right-looking Cholesky on each row's nonzero columns and solved.

Variables per frame, outside the kernel: root translation (3), root rotation (world axis-angle, 3), the
joints (J).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ikmr_cli.robot.kernels import INLINE, JIT, turned


@njit(**INLINE)
def _accumulate(hess: np.ndarray, grad: np.ndarray, lane: int, cols: np.ndarray, vals: np.ndarray, m: int,
                res: float) -> None:
    """J^T J and J^T r of one row (``vals`` on the ascending columns ``cols``, m of them): upper triangle."""
    for a in range(m):
        va = vals[a]
        if va == 0.0:
            continue
        ca = cols[a]
        grad[ca, lane] += va * res
        for b in range(a, m):
            hess[ca, cols[b], lane] += va * vals[b]


@njit(**INLINE)
def _add_rows(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, rows: np.ndarray, right: np.ndarray,
              res: np.ndarray, m: int) -> None:
    """rows^T right (upper triangle) and rows^T res into the normal equations of the four lanes, on the
    ascending columns ``cols`` (``rows``, ``right`` (3, m, 4), ``res`` (3, 4)): J^T J and J^T r of a key
    body's three rows (``right`` = ``rows``), one update of each entry for the three. The lanes are written
    out so that the vectoriser puts them in one register; each lane's sums are those it would have alone."""
    for a in range(m):
        ca = cols[a]
        p0, p1, p2, p3 = rows[0, a, 0], rows[0, a, 1], rows[0, a, 2], rows[0, a, 3]
        q0, q1, q2, q3 = rows[1, a, 0], rows[1, a, 1], rows[1, a, 2], rows[1, a, 3]
        r0, r1, r2, r3 = rows[2, a, 0], rows[2, a, 1], rows[2, a, 2], rows[2, a, 3]
        grad[ca, 0] += p0 * res[0, 0] + q0 * res[1, 0] + r0 * res[2, 0]
        grad[ca, 1] += p1 * res[0, 1] + q1 * res[1, 1] + r1 * res[2, 1]
        grad[ca, 2] += p2 * res[0, 2] + q2 * res[1, 2] + r2 * res[2, 2]
        grad[ca, 3] += p3 * res[0, 3] + q3 * res[1, 3] + r3 * res[2, 3]
        for b in range(a, m):
            cb = cols[b]
            hess[ca, cb, 0] += p0 * right[0, b, 0] + q0 * right[1, b, 0] + r0 * right[2, b, 0]
            hess[ca, cb, 1] += p1 * right[0, b, 1] + q1 * right[1, b, 1] + r1 * right[2, b, 1]
            hess[ca, cb, 2] += p2 * right[0, b, 2] + q2 * right[1, b, 2] + r2 * right[2, b, 2]
            hess[ca, cb, 3] += p3 * right[0, b, 3] + q3 * right[1, b, 3] + r3 * right[2, b, 3]


@njit(**INLINE)
def _height_basis(root: np.ndarray, f: int, lane: int, axes: np.ndarray, moment: np.ndarray, chain: np.ndarray,
                  b: int, count: int, cols: np.ndarray, basis: np.ndarray) -> int:
    """The height row of a point (x, y, z) on body b is u0 + x u1 + y u2 (``_key_rows``' third row):
    ``basis[:, :m, lane]`` = u0, u1, u2 on the columns ``cols``; returns m."""
    for c in range(count):
        jj = chain[b, c]
        cols[c] = jj
        basis[0, c, lane] = -moment[jj, 2, lane]
        basis[1, c, lane] = -axes[jj, 1, lane]
        basis[2, c, lane] = axes[jj, 0, lane]
    nj = axes.shape[0]
    for c in range(6):
        cols[count + c] = nj + c
        basis[0, count + c, lane] = basis[1, count + c, lane] = basis[2, count + c, lane] = 0.0
    basis[0, count + 2, lane] = 1.0  # the root's height
    basis[0, count + 3, lane], basis[2, count + 3, lane] = -root[f, 1], 1.0  # about x: y - root y
    basis[0, count + 4, lane], basis[1, count + 4, lane] = root[f, 0], -1.0  # about y: -(x - root x)
    return count + 6


@njit(**INLINE)
def _add_moments(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, basis: np.ndarray, mom: np.ndarray,
                 part: np.ndarray, m: int, spread: np.ndarray) -> None:
    """basis^T mom basis (upper triangle) and basis^T part into the four lanes' normal equations on
    ``cols`` (``basis`` (3, m, 4), ``mom`` (3, 3, 4) symmetric, ``part`` (3, 4); ``spread`` is scratch
    (3, m, 4))."""
    for i in range(3):
        for b in range(m):
            for lane in range(4):
                spread[i, b, lane] = (mom[i, 0, lane] * basis[0, b, lane] + mom[i, 1, lane] * basis[1, b, lane]
                                      + mom[i, 2, lane] * basis[2, b, lane])
    _add_rows(hess, grad, cols, basis, spread, part, m)


@njit(**INLINE)
def _external(c: int, nj: int) -> int:
    """The variable (root translation, root rotation, joints) of the kernel's column c: the kernel orders
    the joints first and the root's six last, so that the factor keeps the zeros between chains that no
    row couples (the legs, the arms with the waist) and the Cholesky skips them."""
    return c + 6 if c < nj else c - nj


@njit(**INLINE)
def _cholesky_solve(hess: np.ndarray, grad: np.ndarray, x: np.ndarray, live: np.ndarray,
                    count: np.ndarray) -> None:
    """x = hess^-1 grad (V, 4) for four symmetric positive definite matrices ``hess`` (V, V, 4), the frames
    side by side in the last axis, given by their upper triangles (overwritten by the factors U, hess =
    U^T U). Right-looking, so every update is a row of four lanes; the lanes are written out so that the
    vectoriser puts them in one register. Each lane's arithmetic is that of its matrix alone. Every row of
    U is used on the columns where one of its lanes is nonzero only (``live`` (V, V), ``count`` (V,):
    scratch), the chains that no row couples keeping their zeros: skipping an entry that is zero in all
    four lanes leaves every sum as it is."""
    v = grad.shape[0]
    for k in range(v):
        d0, d1 = math.sqrt(hess[k, k, 0]), math.sqrt(hess[k, k, 1])
        d2, d3 = math.sqrt(hess[k, k, 2]), math.sqrt(hess[k, k, 3])
        hess[k, k, 0], hess[k, k, 1], hess[k, k, 2], hess[k, k, 3] = d0, d1, d2, d3
        i0, i1, i2, i3 = 1.0 / d0, 1.0 / d1, 1.0 / d2, 1.0 / d3
        m = 0
        for j in range(k + 1, v):
            a0, a1 = hess[k, j, 0] * i0, hess[k, j, 1] * i1
            a2, a3 = hess[k, j, 2] * i2, hess[k, j, 3] * i3
            hess[k, j, 0], hess[k, j, 1], hess[k, j, 2], hess[k, j, 3] = a0, a1, a2, a3
            if a0 != 0.0 or a1 != 0.0 or a2 != 0.0 or a3 != 0.0:
                live[k, m] = j
                m += 1
        count[k] = m
        for p in range(m):
            j = live[k, p]
            a0, a1, a2, a3 = hess[k, j, 0], hess[k, j, 1], hess[k, j, 2], hess[k, j, 3]
            for q in range(p, m):
                i = live[k, q]
                b0, b1, b2, b3 = hess[k, i, 0], hess[k, i, 1], hess[k, i, 2], hess[k, i, 3]
                hess[j, i, 0] -= a0 * b0
                hess[j, i, 1] -= a1 * b1
                hess[j, i, 2] -= a2 * b2
                hess[j, i, 3] -= a3 * b3
    for k in range(v):  # U^T y = grad
        y0, y1 = grad[k, 0] / hess[k, k, 0], grad[k, 1] / hess[k, k, 1]
        y2, y3 = grad[k, 2] / hess[k, k, 2], grad[k, 3] / hess[k, k, 3]
        x[k, 0], x[k, 1], x[k, 2], x[k, 3] = y0, y1, y2, y3
        for q in range(count[k]):
            i = live[k, q]
            b0, b1, b2, b3 = hess[k, i, 0], hess[k, i, 1], hess[k, i, 2], hess[k, i, 3]
            grad[i, 0] -= y0 * b0
            grad[i, 1] -= y1 * b1
            grad[i, 2] -= y2 * b2
            grad[i, 3] -= y3 * b3
    for k in range(v - 1, -1, -1):  # U x = y
        s0, s1, s2, s3 = x[k, 0], x[k, 1], x[k, 2], x[k, 3]
        for q in range(count[k]):
            i = live[k, q]
            b0, b1, b2, b3 = hess[k, i, 0], hess[k, i, 1], hess[k, i, 2], hess[k, i, 3]
            s0 -= b0 * x[i, 0]
            s1 -= b1 * x[i, 1]
            s2 -= b2 * x[i, 2]
            s3 -= b3 * x[i, 3]
        x[k, 0], x[k, 1] = s0 / hess[k, k, 0], s1 / hess[k, k, 1]
        x[k, 2], x[k, 3] = s2 / hess[k, k, 2], s3 / hess[k, k, 3]


@njit(**INLINE)
def _closest(ends: np.ndarray, g1: int, g2: int, c1: np.ndarray, c2: np.ndarray) -> None:
    """Closest points c1, c2 (3,) of the segments ``ends[g1]`` and ``ends[g2]`` (as
    ``jacobians.closest_points``)."""
    a = e = b = c = f = 0.0
    for i in range(3):
        d1, d2 = ends[g1, 1, i] - ends[g1, 0, i], ends[g2, 1, i] - ends[g2, 0, i]
        r = ends[g1, 0, i] - ends[g2, 0, i]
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


@njit(**INLINE)
def _key_rows(pos: np.ndarray, root: np.ndarray, f: int, lane: int, axes: np.ndarray, moment: np.ndarray,
              chain: np.ndarray, b: int, count: int, weight: np.ndarray, k: int, cols: np.ndarray,
              rows: np.ndarray) -> int:
    """The three rows d p_i / dx of body b's origin p (moved by the ``count`` joints ``chain[b]``), root
    ``root[f]``, row i times ``weight[k, i]``, in the kernel's variable order, into ``rows[i, :, lane]``:
    a x p - a x o of each joint, then the root's columns; returns the number of columns."""
    p0, p1, p2 = pos[f, b, 0], pos[f, b, 1], pos[f, b, 2]
    w0, w1, w2 = weight[k, 0], weight[k, 1], weight[k, 2]
    for c in range(count):
        jj = chain[b, c]
        cols[c] = jj
        a0, a1, a2 = axes[jj, 0, lane], axes[jj, 1, lane], axes[jj, 2, lane]
        rows[0, c, lane] = (a1 * p2 - a2 * p1 - moment[jj, 0, lane]) * w0
        rows[1, c, lane] = (a2 * p0 - a0 * p2 - moment[jj, 1, lane]) * w1
        rows[2, c, lane] = (a0 * p1 - a1 * p0 - moment[jj, 2, lane]) * w2
    nj = axes.shape[0]
    for c in range(6):
        cols[count + c] = nj + c
        rows[0, count + c, lane] = rows[1, count + c, lane] = rows[2, count + c, lane] = 0.0
    d0, d1, d2 = p0 - root[f, 0], p1 - root[f, 1], p2 - root[f, 2]
    rows[0, count, lane], rows[1, count + 1, lane], rows[2, count + 2, lane] = w0, w1, w2  # translation
    rows[0, count + 4, lane], rows[0, count + 5, lane] = d2 * w0, -d1 * w0  # rotation: (p - root) x
    rows[1, count + 5, lane], rows[1, count + 3, lane] = d0 * w1, -d2 * w1
    rows[2, count + 3, lane], rows[2, count + 4, lane] = d1 * w2, -d0 * w2
    return 6 + count


@njit(**JIT)
def steps(frames: np.ndarray, root: np.ndarray, pos: np.ndarray, rot: np.ndarray, goal: np.ndarray,
          stance: np.ndarray, lifted: np.ndarray, total: np.ndarray, prior: np.ndarray,
          joint_body: np.ndarray, axis: np.ndarray, chain: np.ndarray, chain_count: np.ndarray,
          key_body: np.ndarray, key_weight: np.ndarray, sole_body: np.ndarray, sole_side: np.ndarray,
          sole_local: np.ndarray, sole_radius: np.ndarray, geom_body: np.ndarray, geom_ends: np.ndarray,
          geom_radius: np.ndarray, pairs: np.ndarray, pair_cols: np.ndarray, pair_one: np.ndarray,
          pair_two: np.ndarray, pair_count: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton steps (M, V) on the ``frames`` (M,) of the pose (root (N, 3), FK ``pos``, ``rot``), in
    ``refine``'s variable order: the normal equations of ``refine._normal_equations`` plus the prior
    (``prior`` per variable times the change ``total`` so far, and ``prior`` + damping on the diagonal),
    solved per frame, and per frame and variable (M, V) the deepest interpenetration (m; the clearance not
    counted) of the live capsule pairs whose separation that joint changes (it moves one of the two bodies;
    -inf: none). ``geom_ends`` (2 G, 3): both ends of each capsule's segment in its body's frame.

    ``weights``: sole, swing, clearance_swing, sqrt(collision), clearance, activation, damping."""
    sole_w, swing_w, clear_swing, scale, clearance, activation, damping = (
        weights[0], weights[1], weights[2], weights[3], weights[4], weights[5], weights[6])
    nj, nv, ng = joint_body.shape[0], prior.shape[0], geom_body.shape[0]
    count = frames.shape[0]
    out = np.empty((count, nv))
    deepest = np.full((count, nv), -np.inf)
    # Four frames at a time, side by side in the last axis of every per-frame array (a short last group
    # repeats its last frame).
    hess, grad, solved = np.empty((nv, nv, 4)), np.empty((nv, 4)), np.empty((nv, 4))
    axes, moment = np.empty((nj, 3, 4)), np.empty((nj, 3, 4))
    cols, vals = np.empty(nv, dtype=np.int64), np.empty(nv)
    rows, res3 = np.empty((3, nv, 4)), np.empty((3, 4))
    mom, spread = np.empty((3, 3, 4)), np.empty((3, nv, 4))
    live_cols, live_count = np.empty((nv, nv), dtype=np.int64), np.empty(nv, dtype=np.int64)
    ends, centre, half = np.empty((ng, 2, 3)), np.empty((ng, 3)), np.empty(ng)
    point, phi = np.empty(3), np.empty(3)
    c1, c2, n = np.empty(3), np.empty(3), np.empty(3)
    for first in range(0, count, 4):
        hess[:] = 0.0
        grad[:] = 0.0
        for lane in range(4):
            f = frames[min(first + lane, count - 1)]
            for jj in range(nj):
                b = joint_body[jj]
                for i in range(3):
                    axes[jj, i, lane] = turned(rot, f, b, i, axis, jj)
                ox, oy, oz = pos[f, b, 0], pos[f, b, 1], pos[f, b, 2]
                moment[jj, 0, lane] = axes[jj, 1, lane] * oz - axes[jj, 2, lane] * oy
                moment[jj, 1, lane] = axes[jj, 2, lane] * ox - axes[jj, 0, lane] * oz
                moment[jj, 2, lane] = axes[jj, 0, lane] * oy - axes[jj, 1, lane] * ox
        # Key bodies toward their targets: a body's three rows in one update.
        for k in range(key_body.shape[0]):
            b = key_body[k]
            m = 0
            for lane in range(4):
                f = frames[min(first + lane, count - 1)]
                m = _key_rows(pos, root, f, lane, axes, moment, chain, b, chain_count[b], key_weight, k, cols, rows)
                for i in range(3):
                    res3[i, lane] = key_weight[k, i] * (pos[f, b, i] - goal[f, k, i])
            _add_rows(hess, grad, cols, rows, rows, res3, m)
        # Stance soles flat on the floor, swing soles above the clearance (their heights only). A height
        # row is affine in its point's x and y, w (u0 + x u1 + y u2) on the foot's columns, so a foot's rows
        # sum to U^T M U with the moments M = sum w^2 (1, x, y)(1, x, y)^T: one update per foot (a lane
        # whose foot has no live row adds zeros).
        nsole = sole_body.shape[0]
        start = 0
        while start < nsole:
            b = sole_body[start]
            stop = start + 1
            while stop < nsole and sole_body[stop] == b:  # a foot's points are listed together
                stop += 1
            live = False
            m = 0
            for lane in range(4):
                f = frames[min(first + lane, count - 1)]
                for a in range(3):  # (no views: each would cost a reference count)
                    res3[a, lane] = 0.0
                    for c in range(3):
                        mom[a, c, lane] = 0.0
                for s in range(start, stop):
                    for i in range(3):
                        point[i] = pos[f, b, i] + turned(rot, f, b, i, sole_local, s)
                    height = point[2] - sole_radius[s]
                    st = stance[f, sole_side[s]]
                    sw = swing_w * (1.0 - st) * lifted[f, sole_side[s]] * (1.0 if height < clear_swing else 0.0)
                    w = math.sqrt(sole_w * st + sw)
                    if w != 0.0:
                        res = (sole_w * st * height + sw * (height - clear_swing)) / max(w, 1e-12)
                        phi[0], phi[1], phi[2] = 1.0, point[0], point[1]
                        for a in range(3):
                            res3[a, lane] += w * res * phi[a]
                            for c in range(3):
                                mom[a, c, lane] += w * w * phi[a] * phi[c]
                        live = True
                m = _height_basis(root, f, lane, axes, moment, chain, b, chain_count[b], cols, rows)
            if live:
                _add_moments(hess, grad, cols, rows, mom, res3, m, spread)
            start = stop
        # Capsule pairs apart (live from ``activation`` outside the clearance, zero residual there), frame by
        # frame: which pairs are live is each frame's own.
        for lane in range(4):
            row = min(first + lane, count - 1)
            f = frames[row]
            for g in range(ng):
                b = geom_body[g]
                for e in range(2):
                    for i in range(3):
                        ends[g, e, i] = pos[f, b, i] + turned(rot, f, b, i, geom_ends, 2 * g + e)
            for g in range(ng):  # each capsule's centre and half length
                span = 0.0
                for i in range(3):
                    centre[g, i] = 0.5 * (ends[g, 0, i] + ends[g, 1, i])
                    span += (ends[g, 1, i] - ends[g, 0, i]) ** 2
                half[g] = 0.5 * math.sqrt(span)
            for p in range(pairs.shape[0]):
                ga, gb = pairs[p, 0], pairs[p, 1]
                # Far apart (centres further than both half lengths and the live band): no row, and no
                # closest points to find (the margin keeps every pair the exact test would take).
                reach = half[ga] + half[gb] + geom_radius[ga] + geom_radius[gb] + clearance + activation + 1e-6
                far = 0.0
                for i in range(3):
                    far += (centre[ga, i] - centre[gb, i]) ** 2
                if far > reach * reach:
                    continue
                _closest(ends, ga, gb, c1, c2)
                dist = math.sqrt((c1[0] - c2[0]) ** 2 + (c1[1] - c2[1]) ** 2 + (c1[2] - c2[2]) ** 2)
                dist = max(dist, 1e-9)
                overlap = geom_radius[ga] + geom_radius[gb] + clearance - dist
                if not overlap > -activation:
                    continue
                for i in range(3):
                    n[i] = (c1[i] - c2[i]) / dist
                d0, d1, d2 = c1[0] - c2[0], c1[1] - c2[1], c1[2] - c2[2]
                # Joint columns: a . (one p1 x n - two p2 x n) - n . (a x o) (one - two); rotation columns:
                # (p1 - p2) x n.
                m = pair_count[p]
                cols[m], cols[m + 1], cols[m + 2] = nj + 3, nj + 4, nj + 5
                vals[m] = -scale * (d1 * n[2] - d2 * n[1])
                vals[m + 1] = -scale * (d2 * n[0] - d0 * n[2])
                vals[m + 2] = -scale * (d0 * n[1] - d1 * n[0])
                x1 = (c1[1] * n[2] - c1[2] * n[1], c1[2] * n[0] - c1[0] * n[2], c1[0] * n[1] - c1[1] * n[0])
                x2 = (c2[1] * n[2] - c2[2] * n[1], c2[2] * n[0] - c2[0] * n[2], c2[0] * n[1] - c2[1] * n[0])
                for c in range(pair_count[p]):
                    jj = pair_cols[p, c]
                    one, two = pair_one[p, c], pair_two[p, c]
                    arm = 0.0
                    for i in range(3):
                        arm += axes[jj, i, lane] * (x1[i] * one - x2[i] * two)
                    nm = n[0] * moment[jj, 0, lane] + n[1] * moment[jj, 1, lane] + n[2] * moment[jj, 2, lane]
                    cols[c] = jj
                    vals[c] = -scale * (arm - nm * (one - two))
                    if one != two:
                        deepest[row, 6 + jj] = max(deepest[row, 6 + jj], overlap - clearance)
                _accumulate(hess, grad, lane, cols, vals, m + 3, scale * max(overlap, 0.0))
            for c in range(nv):
                x = _external(c, nj)
                hess[c, c, lane] += prior[x] + damping
                grad[c, lane] += prior[x] * total[f, x]
        _cholesky_solve(hess, grad, solved, live_cols, live_count)
        for done in range(min(4, count - first)):
            for c in range(nv):
                out[first + done, _external(c, nj)] = -solved[c, done]
    return out, deepest
