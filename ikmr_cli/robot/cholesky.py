"""The step kernel's linear solve: L symmetric positive definite systems side by side in vector lanes
(``robot.lanes``), factorised by a Cholesky that keeps the zeros of their union pattern, and solved.

Each lane's arithmetic is that of its system alone (an entry or term is skipped only where it is zero in
every lane; where one lane's is zero and another's is not, the first subtracts a zero, leaving its sums
as they are), so a frame's solution never depends on the frames beside it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ikmr_cli.robot import lanes as ln
from ikmr_cli.robot.kernels import INLINE


@njit(**INLINE)
def solve(hess: np.ndarray, grad: np.ndarray, x: np.ndarray, live: np.ndarray, count: np.ndarray,
          above: np.ndarray, above_count: np.ndarray, reached: np.ndarray,
          cand: np.ndarray) -> None:
    """x = hess^-1 grad (V, L), V <= 64, for L symmetric positive definite matrices ``hess`` (V, V, L) given
    by their upper triangles (overwritten by the factors U, hess = U^T U).

    Row by row: row j of U is its row of hess less U[k, j] U[k, :] of the rows k above with a nonzero at
    j (ascending k: the order in which a right-looking factorisation subtracts them), summed in registers
    four columns at a time on the columns that those rows reach, then scaled by 1 / U[j, j]. Scratch:
    ``live`` (V, V), ``count`` (V,): each row's nonzero columns (nonzero in one of the lanes); ``above``
    (V, V), ``above_count`` (V,): the rows above with a nonzero at each column; ``reached`` (V,): those
    rows as bits; ``cand`` (V,). The chains that no row couples keep their zeros."""
    v = grad.shape[0]
    if v > 64:
        raise ValueError("cholesky.solve: at most 64 variables")
    one = ln.splat(1.0)
    for j in range(v):
        above_count[j], reached[j] = 0, 0
    for j in range(v):
        nk = above_count[j]
        nc = 0
        for i in range(j + 1, v):  # the columns that the rows above reach
            if reached[j] & reached[i]:
                cand[nc] = i
                nc += 1
        d = ln.load(hess, (j, j))
        for t in range(nk):
            u = ln.load(hess, (above[j, t], j))
            d = ln.sub(d, ln.mul(u, u))
        d = ln.sqrt(d)
        ln.store(hess, (j, j), d)
        inv = ln.div(one, d)
        c = 0
        while c + 4 <= nc:
            i0, i1, i2, i3 = cand[c], cand[c + 1], cand[c + 2], cand[c + 3]
            s0, s1 = ln.load(hess, (j, i0)), ln.load(hess, (j, i1))
            s2, s3 = ln.load(hess, (j, i2)), ln.load(hess, (j, i3))
            for t in range(nk):
                k = above[j, t]
                u = ln.load(hess, (k, j))
                s0 = ln.sub(s0, ln.mul(u, ln.load(hess, (k, i0))))
                s1 = ln.sub(s1, ln.mul(u, ln.load(hess, (k, i1))))
                s2 = ln.sub(s2, ln.mul(u, ln.load(hess, (k, i2))))
                s3 = ln.sub(s3, ln.mul(u, ln.load(hess, (k, i3))))
            ln.store(hess, (j, i0), s0)
            ln.store(hess, (j, i1), s1)
            ln.store(hess, (j, i2), s2)
            ln.store(hess, (j, i3), s3)
            c += 4
        while c < nc:
            i0 = cand[c]
            s0 = ln.load(hess, (j, i0))
            for t in range(nk):
                k = above[j, t]
                s0 = ln.sub(s0, ln.mul(ln.load(hess, (k, j)), ln.load(hess, (k, i0))))
            ln.store(hess, (j, i0), s0)
            c += 1
        m = 0
        for i in range(j + 1, v):
            a = ln.mul(ln.load(hess, (j, i)), inv)
            ln.store(hess, (j, i), a)
            if ln.nonzero(a):
                live[j, m] = i
                m += 1
                above[i, above_count[i]] = j
                above_count[i] += 1
                reached[i] |= 1 << j
        count[j] = m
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
