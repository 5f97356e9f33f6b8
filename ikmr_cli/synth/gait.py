"""Locomotion for the synthesiser: a phase-driven gait model (walk, jog, run, backwards, turns) and
side-stepping.

The stride phase advances at a cadence that grows with speed; a walk-to-run blend lowers the stance
fraction until flight phases appear. The legs come from synth.legs: every stance foot is planted
flat on a footprint under its hip, swing feet lift clear and set down flat, the pelvis travels at
the planned velocity with a dynamically consistent bob, and a leg IK on the person's skeleton puts
the ankles on their targets. The arms swing opposite the legs and the pelvis sways, rolls and turns
(sagittal and transverse keypoints of clinical gait data, e.g. Perry & Burnfield, Gait Analysis;
Novacheck 1998, in the angle convention of synth.pose); the trunk counter-rotates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ikmr_cli.human.fk import human_fk
from ikmr_cli.synth.com import centre_of_mass
from ikmr_cli.synth.legs import SIDES, Stride, plan_legs
from ikmr_cli.synth.pose import (
    MIRROR,
    J,
    Track,
    clip_to_ranges,
    ease,
    periodic,
    posed_quats,
    smooth_noise,
)

# Left-arm keypoints (phase, degrees) of a normal walk (about 1.2 m/s) and of a run (about 3 m/s).
_WALK_LEFT = {
    ("shoulder", 0): [(0, 15), (.25, 0), (.5, -15), (.75, 0)],
    ("elbow", 1): [(0, 0), (.25, -6), (.5, -12), (.75, -6)],
}
_RUN_LEFT = {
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
_WALK_DUTY, _RUN_DUTY = 0.62, 0.34  # stance fraction of the stride
_PAD_S = 1.5  # the plan is extended this long at both ends so that every footprint is defined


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
    heel behind it and the toe ahead of it, in the foot frame; ``offsets`` the skeleton's rest
    offsets (22, 3) that the leg IK works on."""

    thigh: float
    shank: float
    drop: float
    heel: float
    toe: float
    offsets: np.ndarray | None = None


@dataclass
class GaitPlan:
    """Time-varying gait parameters, one value per frame: ``speed`` 0 (slow) .. 1 (fast) within the
    gait, ``run`` 0 (walk) .. 1 (run), ``move`` 0 (standing) .. 1 (full stride), ``turn`` heading
    rate (rad/s); ``backwards`` walks backwards; ``side`` +1 / -1 side-steps to the left / right
    instead of walking forward; ``advance`` scales the distance made per stride (small for turning
    on the spot)."""

    speed: np.ndarray
    run: np.ndarray
    move: np.ndarray
    turn: np.ndarray
    backwards: bool = False
    side: float = 0.0
    advance: float = 1.0


def _pad(x: np.ndarray, k: int) -> np.ndarray:
    return np.pad(x, (k, k), mode="edge")


def gait(plan: GaitPlan, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator,
         leg: Leg) -> Track:
    """A gait track from a plan; ``base`` is the person's standing pose (22, 3). The legs are solved
    (synth.legs) so that stance feet stay planted while the pelvis moves at the planned velocity."""
    n, pad = plan.speed.size, int(round(_PAD_S * fps))
    speed, g, move, turn = (_pad(x, pad) for x in (plan.speed, plan.run, plan.move, plan.turn))
    freq = (1 - g) * (0.8 + 0.3 * speed) + g * (1.35 + 0.25 * speed)  # strides per second
    amp = move * ((1 - g) * (0.55 + 0.55 * speed) + g * (0.75 + 0.35 * speed))
    velocity = move * ((1 - g) * (0.55 + 0.45 * speed) + g * (1.8 + 1.0 * speed))
    velocity = velocity * plan.advance * (0.7 if plan.backwards else 0.35 if plan.side else 1.0)
    duty = (1 - g) * _WALK_DUTY + g * _RUN_DUTY
    phase = rng.uniform() + np.cumsum(freq) / fps
    curves = (1 - g)[:, None, None] * _evaluate(_WALK_ROWS, phase) + g[:, None, None] * _evaluate(_RUN_ROWS, phase)
    angles = clip_to_ranges(base + (0.0 * amp if plan.side else amp)[:, None, None] * curves)
    yaw = yaw0 + (np.cumsum(turn) - np.cumsum(turn)[pad - 1]) / fps
    direction = yaw + (np.pi if plan.backwards else plan.side * np.pi / 2)
    lift = ease(move / 0.1) * leg_length(leg) * ((1 - g) * 0.13 + g * 0.16)
    stride = Stride(phase=phase, freq=freq, duty=duty,
                    velocity=velocity[:, None] * np.column_stack([np.cos(direction), np.sin(direction)]),
                    yaw=yaw, clearance=lift, widen=0.01 + (0.25 * velocity / freq if plan.side else 0.0 * freq),
                    reach=(1 - g) * 0.99 + g * 0.96, fps=fps, run=g)
    offset = None
    for _ in range(2):  # the second pass balances the whole-body centre of mass of the first pass's pose
        legs, stance, root = plan_legs(stride, angles[:, J["pelvis"]], leg.offsets, leg.drop, offset)
        for side in SIDES:
            hip, knee, ankle = legs[side]
            angles[:, J[f"{side}_hip"]], angles[:, J[f"{side}_knee"]], angles[:, J[f"{side}_ankle"]] = hip, knee, ankle
            angles[:, J[f"{side}_foot"]] = 0.0
        offset = _com_offset(angles, yaw, leg.offsets)
    keep = slice(pad, pad + n)
    still = lift[keep] < 0.005
    support = (stance[keep] | still[:, None]).astype(np.float64)
    airborne = ~stance[keep].any(axis=1) & ~still & (duty[keep] < 0.5)
    forward = velocity[keep] if not (plan.backwards or plan.side) else np.full(n, np.nan)
    return Track(angles[keep], yaw[keep], airborne, np.where(airborne, forward, np.nan), support,
                 root[keep] - np.r_[root[pad, :2], 0.0])


def _com_offset(angles: np.ndarray, yaw: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 2) horizontal offset of the whole-body centre of mass from the pelvis for a pose track."""
    joints, _ = human_fk(posed_quats(angles, yaw), np.zeros(3), offsets)
    return centre_of_mass(np.asarray(joints))[:, :2]


def leg_length(leg: Leg) -> float:
    """Hip-to-sole height of the straight leg (m)."""
    return leg.thigh + leg.shank + leg.drop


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
