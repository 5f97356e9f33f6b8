"""The refinement's Gauss-Newton step on CPU, compiled (numba): the normal equations of each frame and
their solve.

The mathematics is that of the torch path (``refine._normal_equations``, ``robot.jacobians``), in float64,
every frame's arithmetic its own: eight frames side by side in the last axis of the per-frame arrays
(``robot.lanes``: one vector register), each lane computing what it would alone, so a clip refined alone
or beside others gives the same bytes. A frame's rows are formed in its lane; the updates of J^T W J,
the Cholesky and the solve run on all eight lanes at once. Which entries are skipped as zero is decided
on all eight (an entry is skipped where it is zero in every lane; where a lane's entry is zero and
another's is not, the lane adds a zero, which leaves its sums as they are).

The structure is used instead of padding: each row of the Jacobian is formed on its nonzero columns only
(the root's and those of the joints that move its body), a key body's three rows and a foot's sole rows
(through their moments) go in as one update, only the capsule pairs within their activation distance
make rows (far ones are skipped on their centres before any closest point; a pair's columns are the same
in every frame, so one update takes the eight lanes' rows), and J^T W J is accumulated on the upper
triangle with the joints ordered before the root (the factor keeps the zeros between uncoupled chains),
factorised in place by a right-looking Cholesky on each row's nonzero columns and solved.

Variables per frame, outside the kernel: root translation (3), root rotation (world axis-angle, 3), the
joints (J).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ikmr_cli.robot import lanes as ln
from ikmr_cli.robot.kernels import INLINE, JIT, turned

L = ln.LANES


@njit(**INLINE)
def _accumulate(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, vals: np.ndarray, m: int,
                res: np.ndarray) -> None:
    """J^T J and J^T r of one row in each lane (``vals`` (m, L) on the ascending columns ``cols``, residuals
    ``res`` (L,)): upper triangle."""
    r = ln.load(res, ())
    for a in range(m):
        va = ln.load(vals, a)
        if not ln.nonzero(va):
            continue
        ca = cols[a]
        ln.store(grad, ca, ln.add(ln.load(grad, ca), ln.mul(va, r)))
        for b in range(a, m):
            cb = cols[b]
            ln.store(hess, (ca, cb), ln.add(ln.load(hess, (ca, cb)), ln.mul(va, ln.load(vals, b))))


@njit(**INLINE)
def _add_rows(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, rows: np.ndarray, right: np.ndarray,
              res: np.ndarray, m: int) -> None:
    """rows^T right (upper triangle) and rows^T res into the normal equations of the lanes, on the
    ascending columns ``cols`` (``rows``, ``right`` (3, m, L), ``res`` (3, L)): J^T J and J^T r of a key
    body's three rows (``right`` = ``rows``), one update of each entry for the three."""
    r0, r1, r2 = ln.load(res, 0), ln.load(res, 1), ln.load(res, 2)
    for a in range(m):
        ca = cols[a]
        p, q, r = ln.load(rows, (0, a)), ln.load(rows, (1, a)), ln.load(rows, (2, a))
        g = ln.add(ln.add(ln.mul(p, r0), ln.mul(q, r1)), ln.mul(r, r2))
        ln.store(grad, ca, ln.add(ln.load(grad, ca), g))
        for b in range(a, m):
            cb = cols[b]
            h = ln.add(ln.add(ln.mul(p, ln.load(right, (0, b))), ln.mul(q, ln.load(right, (1, b)))),
                       ln.mul(r, ln.load(right, (2, b))))
            ln.store(hess, (ca, cb), ln.add(ln.load(hess, (ca, cb)), h))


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
    """basis^T mom basis (upper triangle) and basis^T part into the lanes' normal equations on ``cols``
    (``basis`` (3, m, L), ``mom`` (3, 3, L) symmetric, ``part`` (3, L); ``spread`` is scratch (3, m, L))."""
    for i in range(3):
        m0, m1, m2 = ln.load(mom, (i, 0)), ln.load(mom, (i, 1)), ln.load(mom, (i, 2))
        for b in range(m):
            u = ln.add(ln.mul(m0, ln.load(basis, (0, b))), ln.mul(m1, ln.load(basis, (1, b))))
            ln.store(spread, (i, b), ln.add(u, ln.mul(m2, ln.load(basis, (2, b)))))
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
    """x = hess^-1 grad (V, L) for L symmetric positive definite matrices ``hess`` (V, V, L), the frames
    side by side in the last axis, given by their upper triangles (overwritten by the factors U, hess =
    U^T U). Right-looking, so every update is one vector of the L lanes, each lane's arithmetic that of its
    matrix alone. Every row of U is used on the columns where one of its lanes is nonzero only (``live``
    (V, V), ``count`` (V,): scratch), the chains that no row couples keeping their zeros: skipping an entry
    that is zero in every lane leaves every sum as it is."""
    v = grad.shape[0]
    one = ln.splat(1.0)
    for k in range(v):
        d = ln.sqrt(ln.load(hess, (k, k)))
        ln.store(hess, (k, k), d)
        inv = ln.div(one, d)
        m = 0
        for j in range(k + 1, v):
            a = ln.mul(ln.load(hess, (k, j)), inv)
            ln.store(hess, (k, j), a)
            if ln.nonzero(a):
                live[k, m] = j
                m += 1
        count[k] = m
        for p in range(m):
            j = live[k, p]
            a = ln.load(hess, (k, j))
            for q in range(p, m):
                i = live[k, q]
                ln.store(hess, (j, i), ln.sub(ln.load(hess, (j, i)), ln.mul(a, ln.load(hess, (k, i)))))
    for k in range(v):  # U^T y = grad
        y = ln.div(ln.load(grad, k), ln.load(hess, (k, k)))
        ln.store(x, k, y)
        for q in range(count[k]):
            i = live[k, q]
            ln.store(grad, i, ln.sub(ln.load(grad, i), ln.mul(y, ln.load(hess, (k, i)))))
    for k in range(v - 1, -1, -1):  # U x = y
        s = ln.load(x, k)
        for q in range(count[k]):
            i = live[k, q]
            s = ln.sub(s, ln.mul(ln.load(hess, (k, i)), ln.load(x, i)))
        ln.store(x, k, ln.div(s, ln.load(hess, (k, k))))


@njit(**INLINE)
def _closest(ends: np.ndarray, lane: int, g1: int, g2: int, c1: np.ndarray, c2: np.ndarray) -> None:
    """Closest points c1, c2 (3,) of the segments ``ends[lane, g1]`` and ``ends[lane, g2]`` (as
    ``jacobians.closest_points``)."""
    a = e = b = c = f = 0.0
    for i in range(3):
        d1, d2 = ends[lane, g1, 1, i] - ends[lane, g1, 0, i], ends[lane, g2, 1, i] - ends[lane, g2, 0, i]
        r = ends[lane, g1, 0, i] - ends[lane, g2, 0, i]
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
        c1[i] = ends[lane, g1, 0, i] + s * (ends[lane, g1, 1, i] - ends[lane, g1, 0, i])
        c2[i] = ends[lane, g2, 0, i] + t * (ends[lane, g2, 1, i] - ends[lane, g2, 0, i])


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
    # L frames at a time, side by side in the last axis of every per-frame array (a short last group
    # repeats its last frame).
    hess, grad, solved = np.empty((nv, nv, L)), np.empty((nv, L)), np.empty((nv, L))
    axes, moment = np.empty((nj, 3, L)), np.empty((nj, 3, L))
    cols, vals, resid = np.empty(nv, dtype=np.int64), np.empty((nv, L)), np.empty(L)
    rows, res3 = np.empty((3, nv, L)), np.empty((3, L))
    mom, spread = np.empty((3, 3, L)), np.empty((3, nv, L))
    live_cols, live_count = np.empty((nv, nv), dtype=np.int64), np.empty(nv, dtype=np.int64)
    ends, centre, half = np.empty((L, ng, 2, 3)), np.empty((ng, 3, L)), np.empty((ng, L))
    point, phi = np.empty(3), np.empty(3)
    c1, c2, n = np.empty(3), np.empty(3), np.empty(3)
    zero = ln.splat(0.0)
    for first in range(0, count, L):
        for c in range(nv):  # the upper triangles
            ln.store(grad, c, zero)
            for e in range(c, nv):
                ln.store(hess, (c, e), zero)
        for lane in range(L):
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
            for lane in range(L):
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
            for lane in range(L):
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
        # Capsule pairs apart (live from ``activation`` outside the clearance, zero residual there): which
        # pairs are live is each frame's own; a pair's row is on the same columns in every frame, so the
        # lanes where it is live go in as one update (the others add zeros).
        for lane in range(L):
            f = frames[min(first + lane, count - 1)]
            for g in range(ng):
                b = geom_body[g]
                span = 0.0
                for e in range(2):
                    for i in range(3):
                        ends[lane, g, e, i] = pos[f, b, i] + turned(rot, f, b, i, geom_ends, 2 * g + e)
                for i in range(3):  # each capsule's centre and half length
                    centre[g, i, lane] = 0.5 * (ends[lane, g, 0, i] + ends[lane, g, 1, i])
                    span += (ends[lane, g, 1, i] - ends[lane, g, 0, i]) ** 2
                half[g, lane] = 0.5 * math.sqrt(span)
        for p in range(pairs.shape[0]):
            ga, gb = pairs[p, 0], pairs[p, 1]
            # Far apart (centres further than both half lengths and the live band): no row, and no
            # closest points to find (the margin keeps every pair the exact test would take).
            reach = ln.add(ln.add(ln.load(half, ga), ln.load(half, gb)), ln.splat(geom_radius[ga]))
            reach = ln.add(ln.add(reach, ln.splat(geom_radius[gb])), ln.splat(clearance))
            reach = ln.add(ln.add(reach, ln.splat(activation)), ln.splat(1e-6))
            far = zero
            for i in range(3):
                gap = ln.sub(ln.load(centre, (ga, i)), ln.load(centre, (gb, i)))
                far = ln.add(far, ln.mul(gap, gap))
            if not ln.any_le(far, ln.mul(reach, reach)):
                continue
            m = pair_count[p]
            hit = False
            for lane in range(L):
                row = min(first + lane, count - 1)
                overlap = -np.inf
                if far[lane] <= reach[lane] * reach[lane]:
                    _closest(ends, lane, ga, gb, c1, c2)
                    dist = math.sqrt((c1[0] - c2[0]) ** 2 + (c1[1] - c2[1]) ** 2 + (c1[2] - c2[2]) ** 2)
                    dist = max(dist, 1e-9)
                    overlap = geom_radius[ga] + geom_radius[gb] + clearance - dist
                if not overlap > -activation:
                    for c in range(m + 3):
                        vals[c, lane] = 0.0
                    resid[lane] = 0.0
                    continue
                hit = True
                for i in range(3):
                    n[i] = (c1[i] - c2[i]) / dist
                d0, d1, d2 = c1[0] - c2[0], c1[1] - c2[1], c1[2] - c2[2]
                # Joint columns: a . (one p1 x n - two p2 x n) - n . (a x o) (one - two); rotation columns:
                # (p1 - p2) x n.
                vals[m, lane] = -scale * (d1 * n[2] - d2 * n[1])
                vals[m + 1, lane] = -scale * (d2 * n[0] - d0 * n[2])
                vals[m + 2, lane] = -scale * (d0 * n[1] - d1 * n[0])
                x1 = (c1[1] * n[2] - c1[2] * n[1], c1[2] * n[0] - c1[0] * n[2], c1[0] * n[1] - c1[1] * n[0])
                x2 = (c2[1] * n[2] - c2[2] * n[1], c2[2] * n[0] - c2[0] * n[2], c2[0] * n[1] - c2[1] * n[0])
                for c in range(m):
                    jj = pair_cols[p, c]
                    one, two = pair_one[p, c], pair_two[p, c]
                    arm = 0.0
                    for i in range(3):
                        arm += axes[jj, i, lane] * (x1[i] * one - x2[i] * two)
                    nm = n[0] * moment[jj, 0, lane] + n[1] * moment[jj, 1, lane] + n[2] * moment[jj, 2, lane]
                    vals[c, lane] = -scale * (arm - nm * (one - two))
                    if one != two:
                        deepest[row, 6 + jj] = max(deepest[row, 6 + jj], overlap - clearance)
                resid[lane] = scale * max(overlap, 0.0)
            if hit:
                for c in range(m):
                    cols[c] = pair_cols[p, c]
                cols[m], cols[m + 1], cols[m + 2] = nj + 3, nj + 4, nj + 5
                _accumulate(hess, grad, cols, vals, m + 3, resid)
        for lane in range(L):
            f = frames[min(first + lane, count - 1)]
            for c in range(nv):
                x = _external(c, nj)
                hess[c, c, lane] += prior[x] + damping
                grad[c, lane] += prior[x] * total[f, x]
        _cholesky_solve(hess, grad, solved, live_cols, live_count)
        for done in range(min(L, count - first)):
            for c in range(nv):
                out[first + done, _external(c, nj)] = -solved[c, done]
    return out, deepest
