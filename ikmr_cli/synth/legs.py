"""Planted-foot locomotion for the synthesiser: footprints, swing paths, a pelvis path and leg IK.

The gait model (synth.gait) gives per-frame stride phase, cadence, speed, stance fraction and
heading; this module turns them into leg angles that keep every stance foot fixed and flat on the
floor while the pelvis travels at the planned speed:

- each stance of a leg has one footprint, under its hip at mid-stance (the pelvis path is the
  integral of the planned velocity), its yaw the heading then;
- a swing foot lifts flat, travels to the next footprint along a minimum-jerk path while it is up
  (its horizontal motion starts after and ends before the clearance ramps), and sets down flat;
- the pelvis height is a smooth level below what the legs can reach, plus a bob that is dynamically
  consistent: an inverted-pendulum rise over single support for walks, and for runs the motion of a
  body under gravity and a half-sine ground force per stance (ballistic flights, no landing impulse);
- an analytic two-link IK on the skeleton's own rest offsets places each ankle on its target (knee a
  hinge, the knee pointing along the foot) and turns the ankle so that the sole is level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d
from scipy.spatial.transform import Rotation

from ikmr_cli.synth.com import balanced_path, centre_of_pressure, load_share
from ikmr_cli.synth.pose import GRAVITY, RANGES, J, ease, heading_rotation

SIDES = ("left", "right")
_BOB_M = 0.012  # most rise (m) of the pelvis over a walking stance, for a 0.8 m leg


@dataclass
class Stride:
    """Per-frame inputs of the leg solver (all (T,) unless noted): ``phase`` of the left leg in strides
    (0 = left touchdown), ``freq`` strides per second, ``duty`` stance fraction, ``velocity`` (T, 2)
    world pelvis velocity, ``yaw`` heading, ``clearance`` swing foot lift (m), ``widen`` extra outward
    footprint offset (m), ``reach`` usable fraction of the straight leg length; ``fps`` frames/s;
    ``run`` the walk (0) to run (1) blend, which shapes the swing."""

    phase: np.ndarray
    freq: np.ndarray
    duty: np.ndarray
    velocity: np.ndarray
    yaw: np.ndarray
    clearance: np.ndarray
    widen: np.ndarray
    reach: np.ndarray
    fps: float
    run: np.ndarray | float = 0.0


def _angles(rot: Rotation) -> np.ndarray:
    """(T, 3) synth.pose angles (x, y, z) of local rotations: R = Ry(y) Rx(x) Rz(z)."""
    return rot.as_euler("zxy")[:, [1, 2, 0]]


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(x, xp, fp[:, i]) for i in range(fp.shape[1])], axis=1)


def _step_phase(phase: np.ndarray, duty: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stride index, stance mask and swing progress u (0 .. 1) of a leg."""
    k = np.floor(phase)
    frac = phase - k
    stance = frac < duty
    u = np.clip((frac - duty) / np.maximum(1 - duty, 1e-6), 0.0, 1.0)
    return k.astype(int), stance, u


def _lift(u: np.ndarray, run: np.ndarray) -> np.ndarray:
    """Swing clearance profile: a walk's foot lifts quickly over the first 20 % of the swing (it
    leaves the floor band fast) and sets down softly over the last 30 %; a run's takes 25 % each."""
    return ease(u / (0.2 + 0.05 * run)) * ease((1 - u) / (0.3 - 0.05 * run))


def _travel(u: np.ndarray, run: np.ndarray) -> np.ndarray:
    """Horizontal swing progress: none while the foot is low (a walk's first 12 % and last 15 % of
    the swing, a run's first and last 8 %)."""
    start, end = 0.12 - 0.04 * run, 0.85 + 0.07 * run
    return ease((u - start) / (end - start))


def run_bob(s: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Dimensionless pelvis height (units of g T_step^2, 0 at touchdown) over a step's phase ``s`` for a
    stance of ``c`` < 1 steps under a half-sine vertical ground force whose impulse carries the weight:
    z'' = g (pi / (2c) sin(pi s / c) - 1) in stance, -g in flight; periodic position and velocity."""
    v0 = -(1 - c) / 2
    z_st = s / 2 - (c / (2 * np.pi)) * np.sin(np.pi * np.minimum(s, c) / c) - s**2 / 2 + v0 * s
    z_fl = (1 + v0) * (s - c) - (s**2 - c**2) / 2
    return np.where(s < c, z_st, z_fl)


def _leg_chain(offsets: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return offsets[J[f"{side}_hip"]], offsets[J[f"{side}_knee"]], offsets[J[f"{side}_ankle"]]


def _knee_angle(d: np.ndarray, thigh: np.ndarray, shank: np.ndarray) -> np.ndarray:
    """Knee flexion (rad, >= 0) that puts the ankle ``d`` from the hip: |thigh + Rx(k) shank| = d."""
    r1, r2 = np.hypot(thigh[1], thigh[2]), np.hypot(shank[1], shank[2])
    a1, a2 = np.arctan2(thigh[2], thigh[1]), np.arctan2(shank[2], shank[1])
    cos = (d**2 - thigh @ thigh - shank @ shank - 2 * thigh[0] * shank[0]) / (2 * r1 * r2)
    rest = np.angle(np.exp(1j * (a1 - a2)))  # the rest pose's (small) knee angle, wrapped
    return np.clip(rest + np.arccos(np.clip(cos, -1.0, 1.0)), 0.0, np.radians(150.0))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame(axis: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal columns: ``axis``, ``forward`` made orthogonal to it, their cross product."""
    e1 = _unit(axis)
    e2 = _unit(forward - (forward * e1).sum(-1, keepdims=True) * e1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def leg_ik(hip: np.ndarray, pelvis: Rotation, ankle: np.ndarray, foot_yaw: np.ndarray, pitch: np.ndarray,
           offsets: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip, knee and ankle angles (T, 3) that put the ankle at ``ankle`` (T, 3) with the foot yawed
    ``foot_yaw`` and pitched ``pitch`` (rad, > 0 toes down; 0 level), the hip joint at ``hip`` (T, 3)
    and the pelvis world rotation ``pelvis``."""
    _, thigh, shank = _leg_chain(offsets, side)
    reach = ankle - hip
    knee = _knee_angle(np.linalg.norm(reach, axis=1), thigh, shank)
    knee_rot = Rotation.from_euler("x", knee[:, None])
    local = thigh + knee_rot.apply(shank)
    forward = np.column_stack([np.cos(foot_yaw), np.sin(foot_yaw), np.zeros_like(foot_yaw)])
    world = _frame(reach, forward)
    body = _frame(local, np.broadcast_to([0.0, 0.0, 1.0], local.shape))
    thigh_world = Rotation.from_matrix(world @ np.swapaxes(body, 1, 2))
    foot_world = heading_rotation(foot_yaw, np.column_stack([pitch, np.zeros((pitch.size, 2))]))
    hip_local = pelvis.inv() * thigh_world
    ankle_local = (thigh_world * knee_rot).inv() * foot_world
    knee_angles = np.column_stack([knee, np.zeros_like(knee), np.zeros_like(knee)])
    return _angles(hip_local), knee_angles, _angles(ankle_local)


def _footprints(k: np.ndarray, phase: np.ndarray, duty: np.ndarray, hip_xy: np.ndarray,
                yaw: np.ndarray, out: np.ndarray, widen: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Footprint xy (S, 2) and yaw (S,) of strides k.min() .. k.max() + 1: under the hip at mid-stance,
    pushed outward by ``widen`` along ``out`` (T, 2), the leg's outward direction."""
    first = int(k.min())
    strides = np.arange(first, int(k.max()) + 2)
    frames = np.arange(phase.size, dtype=np.float64)
    mid = strides + np.interp(strides + 0.5 * duty.mean(), phase, duty) / 2
    at = np.interp(mid, phase, frames)
    where = _interp_rows(at, frames, hip_xy + widen[:, None] * out)
    return where, np.interp(at, frames, yaw), first


def plan_legs(stride: Stride, posture: np.ndarray, offsets: np.ndarray, drop: float,
              com_offset: np.ndarray | None = None
              ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray, np.ndarray]:
    """Leg angles per side (hip, knee, ankle (T, 3) each), the support mask (T, 2) and the pelvis path
    (T, 3) for a stride plan and the pelvis posture angles (T, 3); ``com_offset`` (T, 2) is where the
    centre of mass is relative to the pelvis (none: at the pelvis)."""
    pelvis = heading_rotation(stride.yaw, posture)
    steps = (stride.velocity[1:] + stride.velocity[:-1]) / (2 * stride.fps)
    root_xy = np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    targets, hips, stances, swings, yaws = {}, {}, [], [], {}
    for i, side in enumerate(SIDES):
        hip_off = pelvis.apply(_leg_chain(offsets, side)[0])
        phase = stride.phase - 0.5 * i
        k, stance, u = _step_phase(phase, stride.duty)
        out = pelvis.apply(np.array([1.0 if side == "left" else -1.0, 0.0, 0.0]))[:, :2]
        prints, print_yaw, first = _footprints(k, phase, stride.duty, root_xy + hip_off[:, :2],
                                               stride.yaw, _unit(out), stride.widen)
        a, b = prints[k - first], prints[k - first + 1]
        w = np.where(stance, 0.0, _travel(u, stride.run))
        xy = a + (b - a) * w[:, None]
        ya, yb = print_yaw[k - first], print_yaw[k - first + 1]
        yaws[side] = ya + (yb - ya) * w
        z = drop + np.where(stance, 0.0, stride.clearance * _lift(u, stride.run))
        targets[side] = np.column_stack([xy, z])
        hips[side] = hip_off
        stances.append(stance)
        swings.append(u)
    # pelvis height: a smooth level the legs reach at every frame, plus the bob
    s = np.mod(2 * stride.phase, 1.0)
    c = 2 * stride.duty
    step_t = 1 / (2 * stride.freq)
    bob_run = GRAVITY * step_t**2 * run_bob(s, np.minimum(c, 0.999))
    _, thigh, shank = _leg_chain(offsets, "left")
    length = np.linalg.norm(thigh + shank)
    reach = stride.reach * length
    touch = np.hypot(np.linalg.norm(stride.velocity, axis=1) * stride.duty / (2 * stride.freq), 0.02)
    amp = np.minimum(0.5 * (reach - np.sqrt(np.maximum(reach**2 - touch**2, 0.0))), _BOB_M * length / 0.8)
    bob = np.where(c < 1.0, bob_run, amp * np.cos(2 * np.pi * (s - c / 2)))
    width = max(1, int(round(0.5 * stride.fps / np.median(stride.freq))))
    z = _level(targets, hips, root_xy, stances, reach, drop, bob, width)
    # balance: the pelvis path over the centre of pressure of the loaded feet
    still = 1 - ease(stride.clearance / max(float(stride.clearance.max()), 1e-9) / 0.5)
    speed = np.linalg.norm(stride.velocity, axis=1, keepdims=True)
    travel = stride.velocity / np.maximum(speed, 1e-9)
    cops, shares = [], []
    for i, side in enumerate(SIDES):
        frac = np.mod(stride.phase - 0.5 * i, 1.0)
        fwd = np.column_stack([np.cos(yaws[side]), np.sin(yaws[side])])
        roll = (np.clip(frac / stride.duty, 0, 1) - 0.5)[:, None] * travel * 0.04 * length / 0.8
        cops.append(targets[side][:, :2] + fwd * 0.02 * length / 0.8 + roll * (1 - still)[:, None])
        shares.append(load_share(stances[i], frac, stride.duty, still))
    cop, total = centre_of_pressure(cops, shares)
    offset = np.zeros_like(root_xy) if com_offset is None else com_offset
    root_xy = balanced_path(root_xy + offset, z, cop, total, stride.fps) - offset
    z = _level(targets, hips, root_xy, stances, reach, drop, bob, width)
    root = np.column_stack([root_xy, z])
    legs = {}
    for i, side in enumerate(SIDES):
        legs[side] = _swing_pitched(root + hips[side], pelvis, targets[side], yaws[side], stances[i],
                                    swings[i], offsets, side)
    return legs, np.column_stack(stances), root


def _swing_pitched(hip: np.ndarray, pelvis: Rotation, ankle: np.ndarray, yaw: np.ndarray, stance: np.ndarray,
                   u: np.ndarray, offsets: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg IK with a level foot, except that a swing foot whose ankle would dorsiflex past its range
    points its toes down by the excess instead (ramped in over the first 15 % of the swing), its
    ankle raised so that the toe keeps the clearance."""
    level = leg_ik(hip, pelvis, ankle, yaw, np.zeros(yaw.size), offsets, side)
    limit = RANGES[J[f"{side}_ankle"], 0, 0] + np.radians(5.0)
    pitch = np.where(stance, 0.0, np.maximum(limit - level[2][:, 0], 0.0) * ease(u / 0.15))
    if not pitch.any():
        return level
    toe = offsets[J[f"{side}_foot"], 2]
    raised = ankle + np.column_stack([np.zeros((yaw.size, 2)), toe * np.sin(pitch)])
    return leg_ik(hip, pelvis, raised, yaw, pitch, offsets, side)


def _level(targets: dict, hips: dict, root_xy: np.ndarray, stances: list, reach: np.ndarray, drop: float,
           bob: np.ndarray, width: int) -> np.ndarray:
    """Pelvis height: ``bob`` on a smooth level at which every stance foot (and every swing foot
    near the floor) is within ``reach`` of its hip."""
    cap = np.full(bob.size, np.inf)
    for i, side in enumerate(SIDES):
        flat = np.linalg.norm(targets[side][:, :2] - root_xy - hips[side][:, :2], axis=1)
        up = np.sqrt(np.maximum(reach**2 - flat**2, 0.0))
        low = stances[i] | (targets[side][:, 2] < drop + 0.02)  # higher swing feet may fall short
        cap = np.where(low, np.minimum(cap, targets[side][:, 2] + up - hips[side][:, 2]), cap)
    return _smooth_below(cap - bob, width) + bob


def _smooth_below(x: np.ndarray, width: int) -> np.ndarray:
    """A smooth curve that never exceeds ``x``: a running minimum over +-width frames, then a Hann-
    weighted mean over +-width frames (each value averaged is below x at the centre frame)."""
    eroded = minimum_filter1d(x, size=2 * width + 1, mode="nearest")
    kernel = np.hanning(2 * width + 3)[1:-1]
    kernel /= kernel.sum()
    padded = np.pad(eroded, width, mode="edge")
    return np.convolve(padded, kernel, mode="valid")
