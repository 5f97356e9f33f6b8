"""Compiled kernels of the refinement on CPU (numba): forward kinematics, points fixed on bodies, the ZMP
and the rest of balance's per-frame work and banded normal equations, rows interpolated between solved
frames, and the pose update of a step (the Gauss-Newton step itself: ``robot.step_kernel``).

Loops in float64 in which every frame's arithmetic is its own (no reductions across frames, no
vector-width tails; the forward kinematics runs frames side by side in vector lanes, ``robot.lanes``, each
lane as it would alone), so a clip's result never depends on the clips beside it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ikmr_cli.jit import JIT
from ikmr_cli.robot import lanes as ln

# Helpers are inlined and take whole arrays with indices: a call or an array view per row would cost a
# reference count update each (more than the row's arithmetic).
INLINE = {**JIT, "inline": "always"}
L = ln.LANES


@njit(**INLINE)
def _quat_matrix(q: np.ndarray, b: int, out: np.ndarray) -> None:
    """The rotation matrix of the quaternion ``q[b]`` (wxyz, (B, 4, L)), scaled to unit length, into
    ``out[b]`` ((B, 3, 3, L)), in every lane."""
    w, x, y, z = ln.load(q, (b, 0)), ln.load(q, (b, 1)), ln.load(q, (b, 2)), ln.load(q, (b, 3))
    one = ln.splat(1.0)
    xx, yy, zz = ln.mul(x, x), ln.mul(y, y), ln.mul(z, z)
    two = ln.div(ln.splat(2.0), ln.add(ln.add(ln.add(ln.mul(w, w), xx), yy), zz))
    xy, xz, yz = ln.mul(x, y), ln.mul(x, z), ln.mul(y, z)
    xw, yw, zw = ln.mul(x, w), ln.mul(y, w), ln.mul(z, w)
    ln.store(out, (b, 0, 0), ln.sub(one, ln.mul(two, ln.add(yy, zz))))
    ln.store(out, (b, 0, 1), ln.mul(two, ln.sub(xy, zw)))
    ln.store(out, (b, 0, 2), ln.mul(two, ln.add(xz, yw)))
    ln.store(out, (b, 1, 0), ln.mul(two, ln.add(xy, zw)))
    ln.store(out, (b, 1, 1), ln.sub(one, ln.mul(two, ln.add(xx, zz))))
    ln.store(out, (b, 1, 2), ln.mul(two, ln.sub(yz, xw)))
    ln.store(out, (b, 2, 0), ln.mul(two, ln.sub(xz, yw)))
    ln.store(out, (b, 2, 1), ln.mul(two, ln.add(yz, xw)))
    ln.store(out, (b, 2, 2), ln.sub(one, ln.mul(two, ln.add(xx, yy))))


@njit(**INLINE)
def turned(rot: np.ndarray, f: int, b: int, i: int, v: np.ndarray, r: int) -> float:
    """Component i of ``rot[f, b] @ v[r]``."""
    return rot[f, b, i, 0] * v[r, 0] + rot[f, b, i, 1] * v[r, 1] + rot[f, b, i, 2] * v[r, 2]


@njit(**INLINE)
def lane_turned(rot: np.ndarray, b: int, i: int, v: np.ndarray, r: int) -> tuple[float, ...]:
    """Component i of ``rot[b] @ v[r]`` in every lane (``rot`` (B, 3, 3, L)), as ``turned``."""
    return ln.add(ln.add(ln.mul(ln.load(rot, (b, i, 0)), ln.splat(v[r, 0])),
                         ln.mul(ln.load(rot, (b, i, 1)), ln.splat(v[r, 1]))),
                  ln.mul(ln.load(rot, (b, i, 2)), ln.splat(v[r, 2])))


@njit(**JIT)
def forward(frames: np.ndarray, root: np.ndarray, quat: np.ndarray, dof: np.ndarray, parent: np.ndarray,
            dof_of: np.ndarray, off_pos: np.ndarray, off_quat: np.ndarray,
            off_axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body positions (N, B, 3) and rotation matrices (N, B, 3, 3) of root poses (N, 3), (N, 4) wxyz and
    joints (N, J), on the rows of ``frames`` (the others are left unset): body b hangs on ``parent[b]`` at
    ``off_pos[b]``, turned by ``off_quat[b]`` and then by its hinge (``dof_of[b]``, -1: fixed) about its
    axis a: ``off ⊗ (cos θ/2, sin θ/2 a)`` = ``cos θ/2 off + sin θ/2 off_axis`` with ``off_axis[b]`` =
    off ⊗ (0, a) (body 0 is the root). ``robot.lanes.LANES`` frames at a time, each in its lane (a short
    last group repeats its last frame); the cosines and sines lane by lane."""
    n, nb, count = root.shape[0], parent.shape[0], frames.shape[0]
    pos = np.empty((n, nb, 3))
    rot = np.empty((n, nb, 3, 3))
    q, lane_pos, lane_rot = np.empty((nb, 4, L)), np.empty((nb, 3, L)), np.empty((nb, 3, 3, L))
    cos, sin = np.empty((nb, L)), np.empty((nb, L))
    for first in range(0, count, L):
        for lane in range(L):
            f = frames[min(first + lane, count - 1)]
            norm = math.sqrt(quat[f, 0] ** 2 + quat[f, 1] ** 2 + quat[f, 2] ** 2 + quat[f, 3] ** 2)
            for i in range(4):
                q[0, i, lane] = quat[f, i] / norm
            for i in range(3):
                lane_pos[0, i, lane] = root[f, i]
            for b in range(1, nb):
                if dof_of[b] >= 0:
                    half = 0.5 * dof[f, dof_of[b]]
                    cos[b, lane], sin[b, lane] = math.cos(half), math.sin(half)
        _quat_matrix(q, 0, lane_rot)
        for b in range(1, nb):
            p = parent[b]
            for i in range(3):
                turn = lane_turned(lane_rot, p, i, off_pos, b)
                ln.store(lane_pos, (b, i), ln.add(ln.load(lane_pos, (p, i)), turn))
            bw, bx = ln.splat(off_quat[b, 0]), ln.splat(off_quat[b, 1])
            by, bz = ln.splat(off_quat[b, 2]), ln.splat(off_quat[b, 3])
            if dof_of[b] >= 0:
                c, s = ln.load(cos, b), ln.load(sin, b)
                bw = ln.add(ln.mul(c, bw), ln.mul(s, ln.splat(off_axis[b, 0])))
                bx = ln.add(ln.mul(c, bx), ln.mul(s, ln.splat(off_axis[b, 1])))
                by = ln.add(ln.mul(c, by), ln.mul(s, ln.splat(off_axis[b, 2])))
                bz = ln.add(ln.mul(c, bz), ln.mul(s, ln.splat(off_axis[b, 3])))
            aw, ax = ln.load(q, (p, 0)), ln.load(q, (p, 1))
            ay, az = ln.load(q, (p, 2)), ln.load(q, (p, 3))
            # q[p] ⊗ (bw, bx, by, bz)
            w = ln.sub(ln.sub(ln.sub(ln.mul(aw, bw), ln.mul(ax, bx)), ln.mul(ay, by)), ln.mul(az, bz))
            x = ln.sub(ln.add(ln.add(ln.mul(aw, bx), ln.mul(ax, bw)), ln.mul(ay, bz)), ln.mul(az, by))
            y = ln.add(ln.add(ln.sub(ln.mul(aw, by), ln.mul(ax, bz)), ln.mul(ay, bw)), ln.mul(az, bx))
            z = ln.add(ln.sub(ln.add(ln.mul(aw, bz), ln.mul(ax, by)), ln.mul(ay, bx)), ln.mul(az, bw))
            ln.store(q, (b, 0), w)
            ln.store(q, (b, 1), x)
            ln.store(q, (b, 2), y)
            ln.store(q, (b, 3), z)
            _quat_matrix(q, b, lane_rot)
        for lane in range(min(L, count - first)):
            f = frames[first + lane]
            for b in range(nb):
                for i in range(3):
                    pos[f, b, i] = lane_pos[b, i, lane]
                    for c in range(3):
                        rot[f, b, i, c] = lane_rot[b, i, c, lane]
    return pos, rot


@njit(**JIT)
def body_points(pos: np.ndarray, rot: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World points (N, B, 3) fixed on every body at ``local`` (B, 3), from FK positions and rotations."""
    n, nb = pos.shape[0], pos.shape[1]
    out = np.empty((n, nb, 3))
    for f in range(n):
        for b in range(nb):
            for i in range(3):
                out[f, b, i] = pos[f, b, i] + turned(rot, f, b, i, local, b)
    return out


@njit(**JIT)
def zmp(centres: np.ndarray, mass: np.ndarray, fps: float, lengths: np.ndarray, gravity: float) -> np.ndarray:
    """ZMP (N, 2) of body centres (N, B, 3) as point masses ``mass`` (B,), clips of ``lengths`` end to end:
    accelerations by second differences within each clip, a clip's end frames taking their neighbours'
    (``balance._second_difference``), none in a clip under 3 frames."""
    n, nb = centres.shape[0], centres.shape[1]
    out = np.empty((n, 2))
    scale = fps * fps
    start = 0
    for length in lengths:
        for t in range(start, start + length):
            mid = min(max(t, start + 1), start + length - 2)  # the frame whose second difference t takes
            lift = num_x = num_y = 0.0
            for b in range(nb):
                ax = ay = az = 0.0
                if length >= 3:
                    ax = (centres[mid - 1, b, 0] - 2.0 * centres[mid, b, 0] + centres[mid + 1, b, 0]) * scale
                    ay = (centres[mid - 1, b, 1] - 2.0 * centres[mid, b, 1] + centres[mid + 1, b, 1]) * scale
                    az = (centres[mid - 1, b, 2] - 2.0 * centres[mid, b, 2] + centres[mid + 1, b, 2]) * scale
                up = mass[b] * (gravity + az)
                lift += up
                num_x += up * centres[t, b, 0] - mass[b] * centres[t, b, 2] * ax
                num_y += up * centres[t, b, 1] - mass[b] * centres[t, b, 2] * ay
            out[t, 0] = num_x / lift
            out[t, 1] = num_y / lift
        start += length
    return out


@njit(**JIT)
def lerp_rows(x: np.ndarray, left: np.ndarray, right: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Rows (N, C): ``x[left] + frac (x[right] - x[left])`` for ``x`` (M, C), ``frac`` (N,)."""
    out = np.empty((left.shape[0], x.shape[1]))
    for t in range(left.shape[0]):
        lo, hi, w = left[t], right[t], frac[t]
        for c in range(x.shape[1]):
            out[t, c] = x[lo, c] + w * (x[hi, c] - x[lo, c])
    return out


@njit(**JIT)
def clip_rows(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
    """In place: every row of ``x`` (N, C) clipped into [``low``, ``high``] (C,) (as ``np.clip``)."""
    for t in range(x.shape[0]):
        for c in range(x.shape[1]):
            v = x[t, c]
            v = low[c] if v < low[c] else v
            x[t, c] = high[c] if v > high[c] else v


@njit(**INLINE)
def _turn(quat: np.ndarray, t: int, vx: float, vy: float, vz: float) -> None:
    """``quat[t]`` (wxyz) turned by the world rotation vector v: scipy's ``(Rotation.from_rotvec(v) *
    Rotation.from_quat(quat[t], scalar_first=True)).as_quat(canonical=True, scalar_first=True)``, its
    operations in its order (the same bits: ``tests/robot/test_kernels.py``)."""
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle <= 1e-3:  # scipy's Taylor series of sin(angle / 2) / angle
        a2 = angle * angle
        scale = 0.5 - a2 / 48 + a2 * a2 / 3840
    else:
        scale = math.sin(angle / 2) / angle
    px, py, pz, pw = vx * scale, vy * scale, vz * scale, math.cos(angle / 2)
    qw, qx, qy, qz = quat[t, 0], quat[t, 1], quat[t, 2], quat[t, 3]
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    cx, cy, cz = py * qz - pz * qy, pz * qx - px * qz, px * qy - py * qx
    rx = pw * qx + qw * px + cx
    ry = pw * qy + qw * py + cy
    rz = pw * qz + qw * pz + cz
    rw = pw * qw - px * qx - py * qy - pz * qz
    norm = math.sqrt(rx * rx + ry * ry + rz * rz + rw * rw)
    rx, ry, rz, rw = rx / norm, ry / norm, rz / norm, rw / norm
    flip = rw < 0 or (rw == 0 and (rx < 0 or (rx == 0 and (ry < 0 or (ry == 0 and rz < 0)))))  # canonical
    sign = -1.0 if flip else 1.0
    quat[t, 0], quat[t, 1], quat[t, 2], quat[t, 3] = sign * rw, sign * rx, sign * ry, sign * rz


@njit(**JIT)
def advance(root: np.ndarray, quat: np.ndarray, dof: np.ndarray, step: np.ndarray, lower: np.ndarray,
            upper: np.ndarray) -> None:
    """In place: the root (N, 3), its wxyz rotation (N, 4) and the joints (N, J) moved by a step (N, 6 + J)
    (root translation, root rotation as a world rotation vector, joints), the joints clipped into
    [``lower``, ``upper``]."""
    for t in range(root.shape[0]):
        for i in range(3):
            root[t, i] += step[t, i]
        _turn(quat, t, step[t, 3], step[t, 4], step[t, 5])
        for j in range(dof.shape[1]):
            v = dof[t, j] + step[t, 6 + j]
            v = lower[j] if v < lower[j] else v
            dof[t, j] = upper[j] if v > upper[j] else v


@njit(**JIT)
def shift_pose(root: np.ndarray, pos: np.ndarray, goal: np.ndarray, share: np.ndarray, shift: np.ndarray) -> None:
    """In place: the root (N, 3) and every body (N, B, 3) moved horizontally by ``shift`` (N, 2), every key
    goal (N, K, 3) by its ``share`` (K,) of it."""
    for t in range(root.shape[0]):
        for i in range(2):
            root[t, i] += shift[t, i]
            for b in range(pos.shape[1]):
                pos[t, b, i] += shift[t, i]
            for k in range(goal.shape[1]):
                goal[t, k, i] += share[k] * shift[t, i]


@njit(**INLINE)
def _difference_row(r: int, start: int, length: int, cols: np.ndarray, vals: np.ndarray, scale: float) -> int:
    """Row r of a clip's second difference (``zmp``'s: the end rows take their neighbours') times
    ``scale``: its columns and values; returns their number (0 in a clip under 3 frames)."""
    if length < 3:
        return 0
    mid = min(max(r, start + 1), start + length - 2)
    for c in range(3):
        cols[c] = mid - 1 + c
    vals[0], vals[1], vals[2] = scale, -2.0 * scale, scale
    return 3


@njit(**JIT)
def balance_bands(error: np.ndarray, weight: np.ndarray, height: np.ndarray, lengths: np.ndarray, fps: float,
                  gravity: float, hold: float, smooth: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """The normal equations of ``balance.balance_shift`` for clips of ``lengths`` end to end, with A = 1 -
    (``height`` / g) d^2/dt^2 and W the ``weight`` (``hold`` where 0): lower bands (3, N) (``bands[k, j]``
    = ``lhs[j + k, j]``) of A^T W A + ``smooth`` D1^T D1 + ``size``, and A^T W ``error`` (N, 2); formed row
    by row of A and D1, never across a clip's ends."""
    n = error.shape[0]
    bands, rhs = np.zeros((3, n)), np.zeros((n, 2))
    cols, vals = np.empty(3, dtype=np.int64), np.empty(3)
    rate = fps * fps
    start = 0
    for length in lengths:
        for r in range(start, start + length):
            w = weight[r] if weight[r] > 0 else hold
            m = _difference_row(r, start, length, cols, vals, -height[r] / gravity * rate)
            for c in range(m):  # A's row: the identity's 1 joins the second difference's entry on r
                if cols[c] == r:
                    vals[c] += 1.0
            if m == 0:
                cols[0], vals[0], m = r, 1.0, 1
            for p in range(m):
                wp = w * vals[p]
                rhs[cols[p], 0] += wp * error[r, 0]
                rhs[cols[p], 1] += wp * error[r, 1]
                for q in range(m):
                    if cols[q] >= cols[p]:
                        bands[cols[q] - cols[p], cols[p]] += wp * vals[q]
            bands[0, r] += size
            if r + 1 < start + length:  # the shift's velocity into the next frame
                bands[0, r] += smooth * rate
                bands[0, r + 1] += smooth * rate
                bands[1, r] -= smooth * rate
        start += length
    return bands, rhs


@njit(**JIT)
def zmp_way(p: np.ndarray, foot_pos: np.ndarray, foot_yaw: np.ndarray, stance: np.ndarray, box: np.ndarray,
            double: float) -> tuple[np.ndarray, np.ndarray]:
    """``balance.zmp_error`` frame by frame (``box``: x low, y low, x high, y high)."""
    n = p.shape[0]
    way, weight = np.zeros((n, 2)), np.zeros(n)
    for t in range(n):
        left, right = stance[t, 0], stance[t, 1]
        count = int(left) + int(right)
        if count == 0 or (count == 2 and not double > 0):
            continue
        side = 0 if left >= right else 1
        if count == 1:
            yaw = foot_yaw[t, side]
        else:
            yaw = math.atan2(math.sin(foot_yaw[t, 0]) + math.sin(foot_yaw[t, 1]),
                             math.cos(foot_yaw[t, 0]) + math.cos(foot_yaw[t, 1]))
        c, s = math.cos(yaw), math.sin(yaw)
        lo_x = lo_y = np.inf
        hi_x = hi_y = -np.inf
        for foot in range(2):
            if count == 1 and foot != side:
                continue
            x = c * foot_pos[t, foot, 0] + s * foot_pos[t, foot, 1]
            y = c * foot_pos[t, foot, 1] - s * foot_pos[t, foot, 0]
            lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
        lx, ly = c * p[t, 0] + s * p[t, 1], c * p[t, 1] - s * p[t, 0]
        wx = min(max(lx, lo_x + box[0]), hi_x + box[2]) - lx
        wy = min(max(ly, lo_y + box[1]), hi_y + box[3]) - ly
        way[t, 0], way[t, 1] = c * wx - s * wy, c * wy + s * wx
        weight[t] = 1.0 if count == 1 else double
    return way, weight


@njit(**JIT)
def support(pos: np.ndarray, rot: np.ndarray, centres: np.ndarray, mass: np.ndarray, feet: np.ndarray,
            lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What balance needs of a pose besides the ZMP, from FK positions (N, B, 3), rotation matrices (N, B,
    3, 3) and body centres of mass (N, B, 3) of clips of ``lengths`` end to end: the horizontal positions
    (N, 2, 2) and headings (N, 2) of the ``feet`` (2,) (yaw of their x axes), and per frame its clip's mean
    centre-of-mass height (N,)."""
    n, nb = pos.shape[0], pos.shape[1]
    foot_xy, yaw, height = np.empty((n, 2, 2)), np.empty((n, 2)), np.empty(n)
    total = 0.0
    for b in range(nb):
        total += mass[b]
    start = 0
    for length in lengths:
        level = 0.0
        for t in range(start, start + length):
            for k in range(2):
                foot = feet[k]
                foot_xy[t, k, 0], foot_xy[t, k, 1] = pos[t, foot, 0], pos[t, foot, 1]
                yaw[t, k] = math.atan2(rot[t, foot, 1, 0], rot[t, foot, 0, 0])
            com = 0.0
            for b in range(nb):
                com += centres[t, b, 2] * mass[b]
            level += com / total
        for t in range(start, start + length):
            height[t] = level / length
        start += length
    return foot_xy, yaw, height
