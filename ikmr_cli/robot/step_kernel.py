"""The refinement's Gauss-Newton step on CPU, compiled (numba): the normal equations of each frame and
their solve.

The mathematics is that of the torch path (``refine._normal_equations``, ``robot.jacobians``), in float64,
every frame's arithmetic its own: eight frames side by side in the last axis of the per-frame arrays
(``robot.lanes``: one vector register), each lane computing what it would alone, so a clip refined alone
or beside others gives the same bytes. The frames' poses are taken into lanes first; the rows, their
updates of J^T W J and the solve (``robot.cholesky``) are vector operations on all eight lanes. Which
entries are skipped as zero is decided on all eight (an entry is skipped where it is zero in every lane;
where a lane's entry is zero and another's is not, the lane adds a zero, which leaves its sums as they
are).

The structure is used instead of padding: each row of the Jacobian is formed on its nonzero columns only
(the root's and those of the joints that move its body), a key body's three rows and a foot's sole rows
(through their moments) go in as one update, only the capsule pairs within their activation distance
make rows (a pair far apart in every lane is skipped on its centres before any closest point; a pair's
columns are the same in every frame, so one update takes the eight lanes' rows, zero in the lanes where
it is not live), and J^T W J is accumulated on the upper triangle with the joints ordered before the
root (the factor keeps the zeros between uncoupled chains).

Variables per frame, outside the kernel: root translation (3), root rotation (world axis-angle, 3), the
joints (J).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ikmr_cli.robot import cholesky
from ikmr_cli.robot import lanes as ln
from ikmr_cli.robot.kernels import INLINE, JIT, lane_turned

L = ln.LANES


@njit(**INLINE)
def _accumulate(hess: np.ndarray, grad: np.ndarray, cols: np.ndarray, vals: np.ndarray, m: int,
                r: tuple[float, ...]) -> None:
    """J^T J and J^T r of one row in each lane (``vals`` (m, L) on the ascending columns ``cols``, residuals
    ``r`` (a lanes vector)): upper triangle."""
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
def _cross(a0: tuple, a1: tuple, a2: tuple, b0: tuple, b1: tuple, b2: tuple) -> tuple:
    """a x b in every lane (3 vectors)."""
    return (ln.sub(ln.mul(a1, b2), ln.mul(a2, b1)), ln.sub(ln.mul(a2, b0), ln.mul(a0, b2)),
            ln.sub(ln.mul(a0, b1), ln.mul(a1, b0)))


@njit(**INLINE)
def _height_basis(root: np.ndarray, axes: np.ndarray, moment: np.ndarray, chain: np.ndarray, b: int,
                  count: int, cols: np.ndarray, basis: np.ndarray) -> int:
    """The height row of a point (x, y, z) on body b is u0 + x u1 + y u2 (``_key_rows``' third row):
    ``basis[:, :m]`` = u0, u1, u2 on the columns ``cols`` (root ``root`` (3, L)); returns m."""
    for c in range(count):
        jj = chain[b, c]
        cols[c] = jj
        ln.store(basis, (0, c), ln.neg(ln.load(moment, (jj, 2))))
        ln.store(basis, (1, c), ln.neg(ln.load(axes, (jj, 1))))
        ln.store(basis, (2, c), ln.load(axes, (jj, 0)))
    nj, zero, one = axes.shape[0], ln.splat(0.0), ln.splat(1.0)
    for c in range(6):
        cols[count + c] = nj + c
        for i in range(3):
            ln.store(basis, (i, count + c), zero)
    ln.store(basis, (0, count + 2), one)  # the root's height
    ln.store(basis, (0, count + 3), ln.neg(ln.load(root, 1)))  # about x: y - root y
    ln.store(basis, (2, count + 3), one)
    ln.store(basis, (0, count + 4), ln.load(root, 0))  # about y: -(x - root x)
    ln.store(basis, (1, count + 4), ln.neg(one))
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
def _closest(ends: np.ndarray, g1: int, g2: int) -> tuple:
    """Closest points c1, c2 (3 vectors each) of the segments ``ends[g1]`` and ``ends[g2]`` (``ends`` (G, 2,
    3, L)) in every lane (as ``jacobians.closest_points``)."""
    zero, unit, tiny = ln.splat(0.0), ln.splat(1.0), ln.splat(1e-12)
    a = e = b = c = f = zero
    for i in range(3):
        d1 = ln.sub(ln.load(ends, (g1, 1, i)), ln.load(ends, (g1, 0, i)))
        d2 = ln.sub(ln.load(ends, (g2, 1, i)), ln.load(ends, (g2, 0, i)))
        r = ln.sub(ln.load(ends, (g1, 0, i)), ln.load(ends, (g2, 0, i)))
        a, e, b = ln.add(a, ln.mul(d1, d1)), ln.add(e, ln.mul(d2, d2)), ln.add(b, ln.mul(d1, d2))
        c, f = ln.add(c, ln.mul(d1, r)), ln.add(f, ln.mul(d2, r))
    a, e = ln.maximum(a, tiny), ln.maximum(e, tiny)
    s = ln.div(ln.sub(ln.mul(b, f), ln.mul(c, e)), ln.maximum(ln.sub(ln.mul(a, e), ln.mul(b, b)), tiny))
    s = ln.minimum(ln.maximum(s, zero), unit)
    t = ln.minimum(ln.maximum(ln.div(ln.add(ln.mul(b, s), f), e), zero), unit)
    s = ln.minimum(ln.maximum(ln.div(ln.sub(ln.mul(b, t), c), a), zero), unit)
    return _along(ends, g1, s), _along(ends, g2, t)


@njit(**INLINE)
def _along(ends: np.ndarray, g: int, s: tuple[float, ...]) -> tuple:
    """The points s of the way along the segments ``ends[g]`` in every lane (3 vectors)."""
    e0, e1, e2 = ln.load(ends, (g, 0, 0)), ln.load(ends, (g, 0, 1)), ln.load(ends, (g, 0, 2))
    return (ln.add(e0, ln.mul(s, ln.sub(ln.load(ends, (g, 1, 0)), e0))),
            ln.add(e1, ln.mul(s, ln.sub(ln.load(ends, (g, 1, 1)), e1))),
            ln.add(e2, ln.mul(s, ln.sub(ln.load(ends, (g, 1, 2)), e2))))


@njit(**INLINE)
def _key_rows(pos: np.ndarray, root: np.ndarray, axes: np.ndarray, moment: np.ndarray, chain: np.ndarray,
              b: int, count: int, weight: np.ndarray, k: int, cols: np.ndarray, rows: np.ndarray) -> int:
    """The three rows d p_i / dx of body b's origin p (``pos`` (B, 3, L), moved by the ``count`` joints
    ``chain[b]``), root ``root`` (3, L), row i times ``weight[k, i]``, in the kernel's variable order, into
    ``rows[i]``: a x p - a x o of each joint, then the root's columns; returns the number of columns."""
    p0, p1, p2 = ln.load(pos, (b, 0)), ln.load(pos, (b, 1)), ln.load(pos, (b, 2))
    w0, w1, w2 = ln.splat(weight[k, 0]), ln.splat(weight[k, 1]), ln.splat(weight[k, 2])
    for c in range(count):
        jj = chain[b, c]
        cols[c] = jj
        a0, a1, a2 = ln.load(axes, (jj, 0)), ln.load(axes, (jj, 1)), ln.load(axes, (jj, 2))
        m0, m1, m2 = ln.load(moment, (jj, 0)), ln.load(moment, (jj, 1)), ln.load(moment, (jj, 2))
        x0, x1, x2 = _cross(a0, a1, a2, p0, p1, p2)
        ln.store(rows, (0, c), ln.mul(ln.sub(x0, m0), w0))
        ln.store(rows, (1, c), ln.mul(ln.sub(x1, m1), w1))
        ln.store(rows, (2, c), ln.mul(ln.sub(x2, m2), w2))
    nj, zero = axes.shape[0], ln.splat(0.0)
    for c in range(6):
        cols[count + c] = nj + c
        for i in range(3):
            ln.store(rows, (i, count + c), zero)
    d0, d1, d2 = ln.sub(p0, ln.load(root, 0)), ln.sub(p1, ln.load(root, 1)), ln.sub(p2, ln.load(root, 2))
    ln.store(rows, (0, count), w0)  # translation
    ln.store(rows, (1, count + 1), w1)
    ln.store(rows, (2, count + 2), w2)
    ln.store(rows, (0, count + 4), ln.mul(d2, w0))  # rotation: (p - root) x
    ln.store(rows, (0, count + 5), ln.mul(ln.neg(d1), w0))
    ln.store(rows, (1, count + 5), ln.mul(d0, w1))
    ln.store(rows, (1, count + 3), ln.mul(ln.neg(d2), w1))
    ln.store(rows, (2, count + 3), ln.mul(d1, w2))
    ln.store(rows, (2, count + 4), ln.mul(ln.neg(d0), w2))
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
    nb, sides = pos.shape[1], stance.shape[1]
    count = frames.shape[0]
    out = np.empty((count, nv))
    deepest = np.full((count, nv), -np.inf)
    # L frames at a time, side by side in the last axis of every per-frame array (a short last group
    # repeats its last frame): their poses (``body_pos``, ``body_rot``, ``body_root``), feet's stance and
    # lift taken into lanes first.
    body_pos, body_rot, body_root = np.empty((nb, 3, L)), np.empty((nb, 3, 3, L)), np.empty((3, L))
    side_stance, side_lifted = np.empty((sides, L)), np.empty((lifted.shape[1], L))
    hess, grad, solved = np.empty((nv, nv, L)), np.empty((nv, L)), np.empty((nv, L))
    axes, moment = np.empty((nj, 3, L)), np.empty((nj, 3, L))
    cols, vals = np.empty(nv, dtype=np.int64), np.empty((nv, L))
    rows, res3 = np.empty((3, nv, L)), np.empty((3, L))
    mom, spread = np.empty((3, 3, L)), np.empty((3, nv, L))
    live_cols, live_count = np.empty((nv, nv), dtype=np.int64), np.empty(nv, dtype=np.int64)
    above, above_count = np.empty((nv, nv), dtype=np.int64), np.empty(nv, dtype=np.int64)
    reached, cand = np.empty(nv, dtype=np.int64), np.empty(nv, dtype=np.int64)
    ends, centre, half = np.empty((ng, 2, 3, L)), np.empty((ng, 3, L)), np.empty((ng, L))
    zero, unit = ln.splat(0.0), ln.splat(1.0)
    lane_frame = np.empty(L, dtype=np.int64)
    for first in range(0, count, L):
        for c in range(nv):  # the upper triangles
            ln.store(grad, c, zero)
            for e in range(c, nv):
                ln.store(hess, (c, e), zero)
        for lane in range(L):
            lane_frame[lane] = frames[min(first + lane, count - 1)]
        for b in range(nb):
            for i in range(3):
                for lane in range(L):
                    body_pos[b, i, lane] = pos[lane_frame[lane], b, i]
                for c in range(3):
                    for lane in range(L):
                        body_rot[b, i, c, lane] = rot[lane_frame[lane], b, i, c]
        for lane in range(L):
            f = lane_frame[lane]
            for i in range(3):
                body_root[i, lane] = root[f, i]
            for side in range(sides):
                side_stance[side, lane] = stance[f, side]
            for side in range(lifted.shape[1]):
                side_lifted[side, lane] = lifted[f, side]
        for jj in range(nj):  # each joint's world axis a and a x o (o: its body's origin)
            b = joint_body[jj]
            for i in range(3):
                ln.store(axes, (jj, i), lane_turned(body_rot, b, i, axis, jj))
            a0, a1, a2 = ln.load(axes, (jj, 0)), ln.load(axes, (jj, 1)), ln.load(axes, (jj, 2))
            o0, o1, o2 = ln.load(body_pos, (b, 0)), ln.load(body_pos, (b, 1)), ln.load(body_pos, (b, 2))
            m0, m1, m2 = _cross(a0, a1, a2, o0, o1, o2)
            ln.store(moment, (jj, 0), m0)
            ln.store(moment, (jj, 1), m1)
            ln.store(moment, (jj, 2), m2)
        # Key bodies toward their targets: a body's three rows in one update.
        for k in range(key_body.shape[0]):
            b = key_body[k]
            m = _key_rows(body_pos, body_root, axes, moment, chain, b, chain_count[b], key_weight, k, cols,
                          rows)
            for lane in range(L):
                f = lane_frame[lane]
                for i in range(3):
                    res3[i, lane] = key_weight[k, i] * (pos[f, b, i] - goal[f, k, i])
            _add_rows(hess, grad, cols, rows, rows, res3, m)
        # Stance soles flat on the floor, swing soles above the clearance (their heights only). A height
        # row is affine in its point's x and y, w (u0 + x u1 + y u2) on the foot's columns, so a foot's rows
        # sum to U^T M U with the moments M = sum w^2 (1, x, y)(1, x, y)^T: one update per foot (a lane
        # whose foot has no live row adds zeros, as does a point with no weight where another lane's has).
        nsole = sole_body.shape[0]
        start = 0
        while start < nsole:
            b = sole_body[start]
            stop = start + 1
            while stop < nsole and sole_body[stop] == b:  # a foot's points are listed together
                stop += 1
            live = False
            for a in range(3):
                ln.store(res3, a, zero)
                for c in range(3):
                    ln.store(mom, (a, c), zero)
            for s in range(start, stop):
                px = ln.add(ln.load(body_pos, (b, 0)), lane_turned(body_rot, b, 0, sole_local, s))
                py = ln.add(ln.load(body_pos, (b, 1)), lane_turned(body_rot, b, 1, sole_local, s))
                pz = ln.add(ln.load(body_pos, (b, 2)), lane_turned(body_rot, b, 2, sole_local, s))
                height = ln.sub(pz, ln.splat(sole_radius[s]))
                st, up = ln.load(side_stance, sole_side[s]), ln.load(side_lifted, sole_side[s] % 2)
                below = ln.where_less(height, ln.splat(clear_swing), unit, zero)
                sw = ln.mul(ln.mul(ln.mul(ln.splat(swing_w), ln.sub(unit, st)), up), below)
                w = ln.sqrt(ln.add(ln.mul(ln.splat(sole_w), st), sw))
                if not ln.nonzero(w):
                    continue
                res = ln.add(ln.mul(ln.mul(ln.splat(sole_w), st), height),
                             ln.mul(sw, ln.sub(height, ln.splat(clear_swing))))
                res = ln.div(res, ln.maximum(w, ln.splat(1e-12)))
                wr, ww = ln.mul(w, res), ln.mul(w, w)
                phi = (unit, px, py)
                for a in range(3):
                    ln.store(res3, a, ln.add(ln.load(res3, a), ln.mul(wr, phi[a])))
                    wp = ln.mul(ww, phi[a])
                    for c in range(3):
                        ln.store(mom, (a, c), ln.add(ln.load(mom, (a, c)), ln.mul(wp, phi[c])))
                live = True
            if live:
                m = _height_basis(body_root, axes, moment, chain, b, chain_count[b], cols, rows)
                _add_moments(hess, grad, cols, rows, mom, res3, m, spread)
            start = stop
        # Capsule pairs apart (live from ``activation`` outside the clearance, zero residual there): which
        # pairs are live is each frame's own; a pair's row is on the same columns in every frame, so the
        # lanes where it is live go in as one update (the others add zeros).
        for g in range(ng):
            b = geom_body[g]
            for e in range(2):
                for i in range(3):
                    end = ln.add(ln.load(body_pos, (b, i)), lane_turned(body_rot, b, i, geom_ends, 2 * g + e))
                    ln.store(ends, (g, e, i), end)
            span = zero
            for i in range(3):  # each capsule's centre and half length
                e0, e1 = ln.load(ends, (g, 0, i)), ln.load(ends, (g, 1, i))
                ln.store(centre, (g, i), ln.mul(ln.splat(0.5), ln.add(e0, e1)))
                d = ln.sub(e1, e0)
                span = ln.add(span, ln.mul(d, d))
            ln.store(half, g, ln.mul(ln.splat(0.5), ln.sqrt(span)))
        for p in range(pairs.shape[0]):
            ga, gb = pairs[p, 0], pairs[p, 1]
            # Far apart in every lane (centres further than both half lengths and the live band): no row,
            # and no closest points to find (the margin keeps every pair the exact test would take).
            reach = ln.add(ln.add(ln.load(half, ga), ln.load(half, gb)), ln.splat(geom_radius[ga]))
            reach = ln.add(ln.add(reach, ln.splat(geom_radius[gb])), ln.splat(clearance))
            reach = ln.add(ln.add(reach, ln.splat(activation)), ln.splat(1e-6))
            reach2 = ln.mul(reach, reach)
            far = zero
            for i in range(3):
                gap = ln.sub(ln.load(centre, (ga, i)), ln.load(centre, (gb, i)))
                far = ln.add(far, ln.mul(gap, gap))
            if not ln.any_le(far, reach2):
                continue
            (c10, c11, c12), (c20, c21, c22) = _closest(ends, ga, gb)
            d0, d1, d2 = ln.sub(c10, c20), ln.sub(c11, c21), ln.sub(c12, c22)
            dist = ln.maximum(ln.sqrt(ln.add(ln.add(ln.mul(d0, d0), ln.mul(d1, d1)), ln.mul(d2, d2))),
                              ln.splat(1e-9))
            overlap = ln.sub(ln.splat(geom_radius[ga] + geom_radius[gb] + clearance), dist)
            # 1 in the lanes where the pair is near and live, else 0
            gate = ln.where_less(reach2, far, zero,
                                 ln.where_less(ln.splat(-activation), overlap, unit, zero))
            if not ln.nonzero(gate):
                continue
            n0, n1, n2 = ln.div(d0, dist), ln.div(d1, dist), ln.div(d2, dist)
            # Joint columns: a . (one p1 x n - two p2 x n) - n . (a x o) (one - two); rotation columns:
            # (p1 - p2) x n.
            m = pair_count[p]
            lever = ln.splat(-scale)
            turn = _cross(d0, d1, d2, n0, n1, n2)
            for i in range(3):
                ln.store(vals, m + i, ln.where_less(zero, gate, ln.mul(lever, turn[i]), zero))
            x1, x2 = _cross(c10, c11, c12, n0, n1, n2), _cross(c20, c21, c22, n0, n1, n2)
            for c in range(m):
                jj = pair_cols[p, c]
                one, two = ln.splat(pair_one[p, c]), ln.splat(pair_two[p, c])
                arm = zero
                for i in range(3):
                    arm = ln.add(arm, ln.mul(ln.load(axes, (jj, i)),
                                             ln.sub(ln.mul(x1[i], one), ln.mul(x2[i], two))))
                nm = ln.add(ln.mul(n0, ln.load(moment, (jj, 0))), ln.mul(n1, ln.load(moment, (jj, 1))))
                nm = ln.add(nm, ln.mul(n2, ln.load(moment, (jj, 2))))
                entry = ln.mul(lever, ln.sub(arm, ln.mul(nm, ln.splat(pair_one[p, c] - pair_two[p, c]))))
                ln.store(vals, c, ln.where_less(zero, gate, entry, zero))
                cols[c] = jj
            res = ln.where_less(zero, gate, ln.mul(ln.splat(scale), ln.maximum(overlap, zero)), zero)
            for lane in range(min(L, count - first)):  # the deepest overlap of each joint's live pairs
                if gate[lane] > 0.0:
                    row = first + lane
                    for c in range(m):
                        if pair_one[p, c] != pair_two[p, c]:
                            jj = pair_cols[p, c]
                            deepest[row, 6 + jj] = max(deepest[row, 6 + jj], overlap[lane] - clearance)
            cols[m], cols[m + 1], cols[m + 2] = nj + 3, nj + 4, nj + 5
            _accumulate(hess, grad, cols, vals, m + 3, res)
        for lane in range(L):
            f = lane_frame[lane]
            for c in range(nv):
                x = _external(c, nj)
                hess[c, c, lane] += prior[x] + damping
                grad[c, lane] += prior[x] * total[f, x]
        cholesky.solve(hess, grad, solved, live_cols, live_count, above, above_count, reached, cand)
        for done in range(min(L, count - first)):
            for c in range(nv):
                out[first + done, _external(c, nj)] = -solved[c, done]
    return out, deepest
