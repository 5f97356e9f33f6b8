"""Locomotion for the synthesiser: a phase-driven gait model (walk, jog, run, backwards, turns) and
side-stepping.

Joint curves are periodic splines over the stride phase (0 = left heel strike) through keypoints of
clinical gait data (sagittal hip, knee, ankle and toe angles of normal walking and of running, e.g.
Perry & Burnfield, Gait Analysis; Novacheck 1998), in the angle convention of synth_pose. The right
leg runs half a stride later; the arms swing opposite the legs; the pelvis bobs (from the legs),
sways (stance-hip adduction), rolls and turns, the trunk counter-rotates. Cadence and amplitude grow
with speed; a walk-to-run blend lowers the stance fraction until flight phases appear. Root
translation is not made here: the synthesiser solves it from the stance foot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ikmr_cli.human.synth_pose import (
    MIRROR,
    J,
    Track,
    ease,
    periodic,
    smooth_noise,
)

# Left-leg / left-arm keypoints (phase, degrees) of a normal walk (about 1.2 m/s) ...
_WALK_LEFT = {
    ("knee", 0): [(0, 5), (.15, 18), (.35, 5), (.45, 6), (.6, 38), (.72, 62), (.85, 35), (.95, 6)],
    ("foot", 0): [(0, 0), (.45, -5), (.55, -20), (.62, -30), (.7, -5), (.85, 0)],
    ("hip", 2): [(0, -2), (.15, -6), (.4, -3), (.6, 3), (.8, 2)],
    ("shoulder", 0): [(0, 15), (.25, 0), (.5, -15), (.75, 0)],
    ("elbow", 1): [(0, 0), (.25, -6), (.5, -12), (.75, -6)],
}
# ... and of a run (about 3 m/s; stance 0 .. 0.38, flight after toe-off).
_RUN_LEFT = {
    ("knee", 0): [(0, 22), (.12, 42), (.38, 20), (.55, 80), (.68, 105), (.85, 55), (.95, 28)],
    ("foot", 0): [(0, 0), (.3, -15), (.38, -25), (.48, -5), (.6, 0)],
    ("hip", 2): [(0, -3), (.15, -7), (.38, -2), (.6, 4), (.85, 2)],
    ("shoulder", 0): [(0, 30), (.25, 0), (.5, -35), (.75, 0)],
    ("elbow", 1): [(0, -70), (.25, -80), (.5, -90), (.75, -80)],
}
# Whole-body curves (pelvis posture, trunk counter-rotation), phase of the left leg.
_WALK_BODY = {
    ("pelvis", 0): [(0, 1.5), (.25, -1.5), (.5, 1.5), (.75, -1.5)],
    ("pelvis", 1): [(0, -4), (.25, 0), (.5, 4), (.75, 0)],
    ("pelvis", 2): [(.2, 4), (.45, 0), (.7, -4), (.95, 0)],
    ("spine2", 1): [(0, 3), (.25, 0), (.5, -3), (.75, 0)],
    ("spine3", 1): [(0, 3), (.25, 0), (.5, -3), (.75, 0)],
}
_RUN_BODY = {
    ("pelvis", 0): [(0, 6), (.25, 3), (.5, 6), (.75, 3)],
    ("pelvis", 1): [(0, -6), (.25, 0), (.5, 6), (.75, 0)],
    ("pelvis", 2): [(.15, 5), (.4, 0), (.65, -5), (.9, 0)],
    ("spine1", 0): [(0, 2), (.5, 2)],
    ("spine2", 1): [(0, 5), (.25, 0), (.5, -5), (.75, 0)],
    ("spine3", 1): [(0, 5), (.25, 0), (.5, -5), (.75, 0)],
}
_WALK_DUTY, _RUN_DUTY = 0.62, 0.38  # stance fraction of the stride
# Foot pitch to the ground (degrees, > 0 heel up): heel strike toes-up, flat foot, heel rise, push-off.
_WALK_PITCH = periodic([(0, -18), (.08, -2), (.12, 0), (.35, 1), (.5, 15), (.62, 45), (.7, 45), (.8, 15), (.9, -12)])
_RUN_PITCH = periodic([(0, -5), (.1, 0), (.2, 2), (.38, 45), (.5, 60), (.7, 30), (.85, -5)])
_FOOT_AHEAD_M = 0.02  # mean ankle position ahead of the hip during the stride

def _table(left: dict, body: dict) -> list[tuple[int, int, float, object]]:
    """(joint index, axis, sign, curve) rows: left curves, their right twins half a stride later
    (mirrored), and the whole-body curves."""
    rows = []
    for (joint, axis), pts in left.items():
        rows.append((J[f"left_{joint}"], axis, 1.0, periodic(pts)))
        rows.append((J[f"right_{joint}"], axis, MIRROR[axis], periodic(pts, shift=0.5)))
    for (joint, axis), pts in body.items():
        rows.append((J[joint], axis, 1.0, periodic(pts)))
    return rows


_WALK_ROWS, _RUN_ROWS = _table(_WALK_LEFT, _WALK_BODY), _table(_RUN_LEFT, _RUN_BODY)


def _evaluate(rows: list, phase: np.ndarray) -> np.ndarray:
    out = np.zeros((phase.size, len(J), 3))
    for joint, axis, sign, curve in rows:
        out[:, joint, axis] = sign * curve(phase)
    return out


@dataclass(frozen=True)
class Leg:
    """Leg geometry (m): thigh and shank lengths; the sole points below the ankle (``drop``), the
    heel behind it and the toe ahead of it, in the foot frame."""

    thigh: float
    shank: float
    drop: float
    heel: float
    toe: float


@dataclass
class GaitPlan:
    """Time-varying gait parameters, one value per frame: ``speed`` 0 (slow) .. 1 (fast) within the
    gait, ``run`` 0 (walk) .. 1 (run), ``move`` 0 (standing) .. 1 (full stride), ``turn`` heading
    rate (rad/s); ``backwards`` plays the stride in reverse; ``side`` +1 / -1 side-steps to the
    left / right instead of walking forward; ``advance`` scales the distance made per stride (small
    for turning on the spot)."""

    speed: np.ndarray
    run: np.ndarray
    move: np.ndarray
    turn: np.ndarray
    backwards: bool = False
    side: float = 0.0
    advance: float = 1.0


def _foot_path(phase: np.ndarray, stride: np.ndarray, duty: np.ndarray) -> np.ndarray:
    """Foot offset from its stride-mean over the stride (``stride`` per stride: metres ahead of the
    hip, or radians of foot yaw): in stance it moves back at constant speed (the body moves over a
    planted foot), in swing a cubic Hermite brings it forward, matching the stance speed at
    lift-off and touch-down."""
    p = np.mod(phase, 1.0)
    stance = p < duty
    u = np.clip((p - duty) / np.maximum(1 - duty, 1e-6), 0.0, 1.0)
    back, ahead, slope = -stride * duty / 2, stride * duty / 2, -stride * (1 - duty)
    swing = ((2 * u**3 - 3 * u**2 + 1) * back + (u**3 - 2 * u**2 + u) * slope
             + (3 * u**2 - 2 * u**3) * ahead + (u**3 - u**2) * slope)
    return np.where(stance, stride * (duty / 2 - p), swing)


def _rocker(pitch: np.ndarray, leg: Leg) -> np.ndarray:
    """How far the foot's ground point (heel while toes are up, toe while the heel is up) moves
    ahead of the ankle as the foot pitches, relative to the flat foot: the ankle path is shifted
    by it so that the ground point, not the ankle, keeps the stance speed (heel and toe rockers)."""
    ahead = np.where(pitch < 0, -leg.heel, leg.toe)
    return -leg.drop * np.sin(pitch) + ahead * (np.cos(pitch) - 1)


def _thigh_angle(ahead: np.ndarray, knee: np.ndarray, leg: Leg) -> np.ndarray:
    """Forward thigh angle (rad) that puts the ankle ``ahead`` of the hip for a knee flexion, from
    the sagittal two-link chain: ahead = a sin(t) + b sin(t - knee) = r sin(t - e)."""
    a, b = leg.thigh, leg.shank
    r = np.hypot(a + b * np.cos(knee), b * np.sin(knee))
    e = np.arctan2(b * np.sin(knee), a + b * np.cos(knee))
    return e + np.arcsin(np.clip(ahead / r, -0.95, 0.95))


def gait(plan: GaitPlan, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator,
         leg: Leg) -> Track:
    """A gait track from a plan; ``base`` is the person's standing pose (22, 3). Hips are solved so that each ankle follows its foot path, and twist so
    that a planted foot keeps its yaw while the body turns."""
    n = plan.speed.size
    g = plan.run
    freq = (1 - g) * (0.78 + 0.25 * plan.speed) + g * (1.3 + 0.2 * plan.speed)  # strides per second
    amp = plan.move * ((1 - g) * (0.55 + 0.55 * plan.speed) + g * (0.75 + 0.35 * plan.speed))
    velocity = plan.move * ((1 - g) * (0.8 + 0.8 * plan.speed) + g * (2.2 + 1.8 * plan.speed))
    velocity = velocity * plan.advance * (0.7 if plan.backwards else 0.45 if plan.side else 1.0)
    duty = (1 - g) * _WALK_DUTY + g * _RUN_DUTY
    step = np.cumsum(freq) / fps
    phase = rng.uniform() + (-step if plan.backwards else step)
    curves = (1 - g)[:, None, None] * _evaluate(_WALK_ROWS, phase) + g[:, None, None] * _evaluate(_RUN_ROWS, phase)
    angles = base + (0.0 * amp if plan.side else amp)[:, None, None] * curves
    # Swing clearance (knee flexion, foot pitch) shrinks less with speed than the stride does.
    lift = plan.move**0.3 * (0.85 + 0.25 * plan.speed)
    pelvis = angles[:, J["pelvis"], 0]
    support = np.zeros((n, 2))
    for i, (side, shift) in enumerate((("left", 0.0), ("right", 0.5))):
        knee = base[J[f"{side}_knee"], 0] + lift * curves[:, J[f"{side}_knee"], 0]
        path = _foot_path(phase + shift, velocity / freq, duty)
        pitch = lift * ((1 - g) * _WALK_PITCH(phase + shift) + g * _RUN_PITCH(phase + shift))
        ahead = 0.0 if plan.side else path - _rocker(pitch, leg)
        thigh = _thigh_angle(_FOOT_AHEAD_M + ahead, knee, leg)
        hip, ankle = angles[:, J[f"{side}_hip"]], angles[:, J[f"{side}_ankle"]]
        angles[:, J[f"{side}_knee"], 0] = knee
        hip[:, 0] = -thigh - pelvis
        hip[:, 1] += _foot_path(phase + shift, plan.turn / freq, duty)
        ankle[:, 0] = (0.0 if plan.side else pitch) + thigh - knee
        if plan.side:
            hip[:, 2] += np.arcsin(np.clip(plan.side * path / (leg.thigh + leg.shank), -0.5, 0.5))
            ankle[:, 2] = -(angles[:, J["pelvis"], 2] + hip[:, 2])
        p = np.mod(phase + shift, 1.0)
        support[:, i] = (p < duty + 0.03) | (p > 0.97) | (plan.move < 0.05)
    airborne = (np.mod(phase, 0.5) > duty) & (duty < 0.5) & (amp > 0.6)
    yaw = yaw0 + np.cumsum(plan.turn) / fps
    return Track(angles, yaw, airborne, np.full(n, np.nan), support)


def locomotion_plan(kind: str, n: int, fps: float, rng: np.random.Generator) -> GaitPlan:
    """The plan of one locomotion kind: a speed with slow drift, a start from standing (sometimes a
    stop at the end), and the heading rate of turns."""
    t = np.arange(n) / fps
    speed0, run0, turn = {
        "walk": (rng.uniform(0.35, 0.65), 0.0, 0.0),
        "walk_slow": (rng.uniform(0.0, 0.3), 0.0, 0.0),
        "walk_fast": (rng.uniform(0.75, 1.0), 0.0, 0.0),
        "jog": (rng.uniform(0.0, 0.4), rng.uniform(0.7, 0.85), 0.0),
        "run": (rng.uniform(0.4, 1.0), 1.0, 0.0),
        "backwards": (rng.uniform(0.0, 0.4), 0.0, 0.0),
        "turn": (rng.uniform(0.2, 0.6), 0.0, np.radians(rng.uniform(20, 60)) * rng.choice([-1, 1])),
        "turn_in_place": (0.0, 0.0, np.radians(rng.uniform(30, 60)) * rng.choice([-1, 1])),
        "sidestep": (rng.uniform(0.0, 1.0), 0.0, 0.0),
    }[kind]
    speed = np.clip(speed0 + smooth_noise(rng, n, fps, (), 1.5, 0.06), 0.0, 1.0)
    move = ease(t / rng.uniform(0.6, 1.2)) if rng.uniform() < 0.6 else np.ones(n)
    if rng.uniform() < 0.3:
        move = move * ease((t[-1] - t) / 0.8)
    if kind == "turn_in_place":
        move = move * 0.5
    turn_rate = turn * np.ones(n) * np.minimum(move / max(move.max(), 1e-9), 1.0)
    side = float(rng.choice([-1.0, 1.0])) if kind == "sidestep" else 0.0
    return GaitPlan(speed, np.full(n, run0), move, turn_rate, backwards=(kind == "backwards"), side=side,
                    advance=0.1 if kind == "turn_in_place" else 1.0)
