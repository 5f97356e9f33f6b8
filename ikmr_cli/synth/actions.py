"""Actions for the synthesiser from a standing stance: reach, wave, swing, punch, kick, squat, bend,
jumps, and smooth random poses for coverage.

Each action is a sequence of events; an event is a short list of key poses (absolute angles, the
first and last one the person's standing pose) at increasing times. Keys are joined by a
shape-preserving interpolation, so angles never overshoot the keys (joint ranges hold). Feet that
stand keep their soles flat (synth.pose.flatten_feet); jumps mark their flight frames.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ikmr_cli.synth.pose import (
    GRAVITY,
    RANGES,
    J,
    Track,
    flatten_feet,
    keyframes,
    mirror_pose,
    set_side,
)

Event = tuple[list[float], list[np.ndarray]]  # key times (s, from the event start) and poses (22, 3)
R = np.radians


def _put(pose: np.ndarray, **joints: tuple[float, float, float]) -> np.ndarray:
    """A copy of ``pose`` with the given joints set to degree triples (right joints: actual angles)."""
    out = pose.copy()
    for name, xyz in joints.items():
        out[J[name]] = R(xyz)
    return out


def _side(pose: np.ndarray, joint: str, left: tuple[float, float, float],
          right: tuple[float, float, float] | None = None) -> np.ndarray:
    """A copy with a left-convention triple on both sides (``right`` overrides the right one)."""
    out = pose.copy()
    set_side(out, joint, R(left), None if right is None else R(right))
    return out


def _timeline(rng: np.random.Generator, n: int, fps: float, base: np.ndarray,
              event: Callable[[np.random.Generator, np.ndarray], Event],
              gap: tuple[float, float] = (0.3, 1.0)) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Events one after another with standing gaps; returns the angle track (n, 22, 3) and each
    event's (start, end) time, from which callers read flight windows."""
    end = n / fps
    times, poses, spans = [0.0], [base], []
    t = rng.uniform(*gap) * 0.5
    while True:
        kt, kp = event(rng, base)
        if t + kt[-1] > end:
            break
        times += [t + k for k in kt]
        poses += kp
        spans.append((t, t + kt[-1]))
        t += kt[-1] + rng.uniform(*gap)
    if times[-1] < end:
        times.append(end)
        poses.append(base)
    return keyframes(np.array(times), np.stack(poses), np.arange(n) / fps), spans


def _guard(pose: np.ndarray) -> np.ndarray:
    """Fists up in front of the chin."""
    return _side(_side(pose, "shoulder", (-45, -20, -65)), "elbow", (0, -125, 0))


def _athletic(pose: np.ndarray, depth: float) -> np.ndarray:
    """Knees and hips bent, trunk over the feet."""
    out = _side(_side(pose, "knee", (25 * depth, 0, 0)), "hip", (-25 * depth, 0, 4))
    out[J["pelvis"], 0] = R(12 * depth)
    return out


def _one_arm(pose: np.ndarray, base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Both arms as posed, or (two times in three) one of them back at its standing angles."""
    side = rng.choice(["both", "left", "right"])
    if side != "both":
        rest = [J[f"{side}_shoulder"], J[f"{side}_elbow"], J[f"{side}_wrist"]]
        pose = pose.copy()
        pose[rest] = base[rest]
    return pose


def _reach(rng: np.random.Generator, base: np.ndarray) -> Event:
    target = _side(base, "shoulder", (rng.uniform(-150, -20), rng.uniform(-30, 20), rng.uniform(-85, 40)))
    target = _one_arm(_side(target, "elbow", (0, rng.uniform(-45, 0), 0)), base, rng)
    if rng.uniform() < 0.3:  # a low reach: knees and hips bend
        knee = rng.uniform(20, 70)
        target = _side(_side(target, "knee", (knee, 0, 0)), "hip", (-0.9 * knee, 0, 5))
        target[J["pelvis"], 0] = R(rng.uniform(10, 35))
    for spine in ("spine1", "spine2", "spine3"):
        target[J[spine]] = R((rng.uniform(0, 12), rng.uniform(-10, 10), rng.uniform(-5, 5)))
    hold = target + rng.normal(0, R(3), target.shape) * (RANGES[..., 1] > RANGES[..., 0])
    out, h, back = rng.uniform(0.5, 1.1), rng.uniform(0.2, 0.8), rng.uniform(0.5, 1.1)
    return [0, out, out + h, out + h + back], [base, target, hold, base]


def _wave(rng: np.random.Generator, base: np.ndarray) -> Event:
    """The left arm (or both) raised and waving side to side at 1.5 .. 2.5 Hz; mirrored half the
    time for the right arm."""
    both = rng.uniform() < 0.3
    arms = ["left_shoulder", "right_shoulder"] if both else ["left_shoulder"]
    elbows = ["left_elbow", "right_elbow"] if both else ["left_elbow"]
    up = _side(base, "shoulder", (rng.uniform(-30, 0), 0, rng.uniform(40, 80)))
    up = _side(up, "elbow", (0, rng.uniform(-60, -20), 0))
    if not both:
        up[[J["right_shoulder"], J["right_elbow"]]] = base[[J["right_shoulder"], J["right_elbow"]]]
    half, swing = 0.5 / rng.uniform(1.5, 2.5), R(rng.uniform(10, 20))
    times, poses = [0.0, rng.uniform(0.5, 0.9)], [base, up]
    for k in range(int(rng.integers(3, 8))):
        pose = up.copy()
        sign = np.array([1.0, -1.0])[: len(arms)] * (1 if k % 2 else -1)
        pose[[J[a] for a in arms], 2] += swing * sign
        pose[[J[e] for e in elbows], 1] += swing * sign
        times.append(times[-1] + half)
        poses.append(pose)
    times += [times[-1] + half, times[-1] + half + rng.uniform(0.5, 0.9)]
    poses += [up, base]
    if rng.uniform() < 0.5:
        poses = [base + mirror_pose(p - base) for p in poses]
    return times, poses


def _swing(rng: np.random.Generator, base: np.ndarray) -> Event:
    """A two-handed swing (bat or golf-like): back-swing, fast down-swing, follow-through."""
    stance = _athletic(base, rng.uniform(0.5, 1.0))
    stance = _side(_side(stance, "shoulder", (-50, -25, -70)), "elbow", (0, -15, 0))
    twist = rng.uniform(15, 25) * rng.choice([-1, 1])

    def turned(frac: float) -> np.ndarray:
        pose = stance.copy()
        pose[J["pelvis"], 1] = R(0.6 * twist * frac)
        for spine in ("spine1", "spine2", "spine3"):
            pose[J[spine], 1] = R(twist * frac / 1.5)
        pose[[J["left_hip"], J["right_hip"]], 1] = -R(0.6 * twist * frac)  # feet stay forward
        pose[[J["left_shoulder"], J["right_shoulder"]], 1] += R(0.6 * twist * frac)
        return pose

    back, down = rng.uniform(0.6, 1.0), rng.uniform(0.2, 0.35)
    return ([0, 0.6, 0.6 + back, 0.6 + back + down, 0.9 + back + down, 1.8 + back + down],
            [base, stance, turned(1.0), turned(-0.9), turned(-1.0), base])


def _punch(rng: np.random.Generator, base: np.ndarray) -> Event:
    guard = _guard(_athletic(base, rng.uniform(0.4, 0.8)))
    times, poses = [0.0, rng.uniform(0.4, 0.6)], [base, guard]
    for _ in range(int(rng.integers(1, 5))):
        side, other = ("left", "right") if rng.uniform() < 0.5 else ("right", "left")
        sign = 1 if side == "left" else -1
        hit = guard.copy()
        height = rng.uniform(-100, -70)
        hit[J[f"{side}_shoulder"]] = R((height, -10 * sign, -85 * sign))
        hit[J[f"{side}_elbow"]] = R((0, -5 * sign, 0))
        for spine in ("spine2", "spine3"):
            hit[J[spine], 1] = R(-12 * sign)
        out, back = rng.uniform(0.13, 0.2), rng.uniform(0.2, 0.3)
        times += [times[-1] + out, times[-1] + out + 0.06, times[-1] + out + 0.06 + back]
        poses += [hit, hit, guard]
    times.append(times[-1] + rng.uniform(0.4, 0.7))
    poses.append(base)
    return times, poses


def _kick(rng: np.random.Generator, base: np.ndarray) -> Event:
    """A front or side kick with the left leg (mirrored for the right half of the time)."""
    ready = _guard(base)
    ready = _side(ready, "knee", (12, 0, 0))
    ready = flatten_feet(_side(ready, "hip", (-10, 0, 3)))
    if rng.uniform() < 0.6:  # front kick
        height = rng.uniform(70, 110)
        chamber = _put(ready, left_hip=(-height + 10, 0, 5), left_knee=(110, 0, 0), left_ankle=(20, 0, 0))
        strike = _put(chamber, left_hip=(-height, 0, 5), left_knee=(rng.uniform(5, 20), 0, 0),
                      left_ankle=(-10, 0, 0), spine1=(-5, 0, 0), spine2=(-5, 0, 0))
    else:  # side kick: the leg goes out sideways, the kicking hip rises
        height = rng.uniform(40, 60)
        chamber = _put(ready, left_hip=(-60, 0, 30), left_knee=(120, 0, 0), pelvis=(5, -20, 15),
                       right_hip=(-15, 0, 0))
        strike = _put(chamber, left_hip=(-20, 0, height), left_knee=(10, 0, 0), left_ankle=(0, 0, -10),
                      spine2=(0, 0, 10), spine3=(0, 0, 10))
    chamber, strike = (flatten_feet(p, ("right",)) for p in (chamber, strike))
    t1, t2, t3, t4 = (rng.uniform(0.25, 0.35), rng.uniform(0.12, 0.2), rng.uniform(0.05, 0.15),
                      rng.uniform(0.2, 0.3))
    keys = [base, ready, chamber, strike, strike, chamber, ready, base]
    times = np.cumsum([0, 0.4, t1, t2, t3, t4, 0.3, 0.5]).tolist()
    if rng.uniform() < 0.5:
        keys = [base + mirror_pose(k - base) for k in keys]
    return times, keys


def _squat(rng: np.random.Generator, base: np.ndarray) -> Event:
    d = rng.uniform(0.4, 1.0)
    low = _side(base, "knee", (130 * d, 0, 0))
    low = _side(low, "hip", (-110 * d, rng.uniform(0, 12), rng.uniform(3, 12)))
    low[J["pelvis"], 0] = R(20 * d)
    for spine in ("spine1", "spine2", "spine3"):
        low[J[spine], 0] = R(5 * d)
    if rng.uniform() < 0.6:
        low = _side(low, "shoulder", (-80 * d - 10, -10, -80))
    low = flatten_feet(low)
    down, hold, up = rng.uniform(0.8, 1.5), rng.uniform(0.05, 0.6), rng.uniform(0.7, 1.2)
    return [0, down, down + hold, down + hold + up], [base, low, low, base]


def _bend(rng: np.random.Generator, base: np.ndarray) -> Event:
    kind = rng.choice(["forward", "forward", "side", "back"])
    pose = base.copy()
    if kind == "forward":
        tilt, knee = rng.uniform(35, 70), rng.uniform(0, 40)
        spine = rng.uniform(8, 20)
        pose = _side(pose, "knee", (knee, 0, 0))
        pose = _side(pose, "hip", (-tilt - knee * 0.5 - rng.uniform(0, 10), 0, 3))
        pose[J["pelvis"], 0] = R(tilt)
        for s in ("spine1", "spine2", "spine3"):
            pose[J[s], 0] = R(spine)
        pose = _side(pose, "shoulder", (-(tilt + 3 * spine) + 10, 0, -80))  # arms hang down
        pose[J["neck"], 0] = R(-15)
    elif kind == "side":
        lean = rng.uniform(8, 15) * rng.choice([-1, 1])
        for s in ("spine1", "spine2", "spine3"):
            pose[J[s], 2] = R(lean)
        pose[J["pelvis"], 2] = R(lean / 3)
    else:
        for s in ("spine1", "spine2", "spine3"):
            pose[J[s], 0] = R(-rng.uniform(6, 12))
        pose[J["pelvis"], 0] = R(-8)
        pose = _side(pose, "knee", (rng.uniform(5, 20), 0, 0))
    pose = flatten_feet(pose)
    down, hold, up = rng.uniform(0.9, 1.8), rng.uniform(0.3, 1.0), rng.uniform(0.9, 1.8)
    return [0, down, down + hold, down + hold + up], [base, pose, pose, base]


def jump_event(rng: np.random.Generator, base: np.ndarray) -> tuple[Event, float, float]:
    """Crouch, take off, fly, land, absorb, recover; also returns the flight start and duration (s)."""
    height = rng.uniform(0.1, 0.35)
    flight = 2 * np.sqrt(2 * height / GRAVITY)
    d = rng.uniform(0.6, 1.0)
    crouch = _side(_side(base, "knee", (95 * d, 0, 0)), "hip", (-75 * d, 0, 4))
    crouch[J["pelvis"], 0] = R(25 * d)
    crouch = flatten_feet(_side(crouch, "shoulder", (35, 0, -75)))
    push = _side(_side(_side(base, "knee", (3, 0, 0)), "hip", (-3, 0, 2)), "ankle", (35, 0, 0))
    push = _side(_side(push, "foot", (-20, 0, 0)), "shoulder", (-150, 0, -70))
    tuck = _side(_side(_side(push, "knee", (45, 0, 0)), "hip", (-35, 0, 4)), "ankle", (15, 0, 0))
    tuck = _side(tuck, "foot", (0, 0, 0))
    land = _side(_side(_side(tuck, "knee", (10, 0, 0)), "hip", (-12, 0, 3)), "ankle", (20, 0, 0))
    land = _side(land, "shoulder", (-60, 0, -60))
    absorb = _side(_side(base, "knee", (70 * d, 0, 0)), "hip", (-55 * d, 0, 4))
    absorb[J["pelvis"], 0] = R(20 * d)
    absorb = flatten_feet(_side(absorb, "shoulder", (-40, 0, -70)))
    t_crouch, t_push = rng.uniform(0.45, 0.7), rng.uniform(0.18, 0.25)
    times = np.cumsum([0, t_crouch, t_push, flight / 2, flight / 2, 0.25, rng.uniform(0.5, 0.8)])
    return (times.tolist(), [base, crouch, push, tuck, land, absorb, base]), times[2], flight


def jumps(n: int, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator,
          forward: bool) -> Track:
    """Repeated jumps in place or forward (0.4 .. 1.2 m each), with ballistic flight phases."""
    flights: list[tuple[float, float, float]] = []

    def event(r: np.random.Generator, b: np.ndarray) -> Event:
        ev, start, duration = jump_event(r, b)
        flights.append((start, duration, r.uniform(0.4, 1.2) / duration if forward else 0.0))
        return ev

    angles, spans = _timeline(rng, n, fps, base, event)
    t = np.arange(n) / fps
    airborne, air_speed = np.zeros(n, dtype=bool), np.full(n, np.nan)
    for (t0, _), (start, duration, speed) in zip(spans, flights, strict=False):
        inside = (t > t0 + start) & (t < t0 + start + duration)
        airborne |= inside
        air_speed[inside] = speed
    return Track(angles, np.full(n, yaw0), airborne, air_speed, np.ones((n, 2)))


def random_poses(n: int, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator) -> Track:
    """Smooth random pose trajectories within the human joint ranges (coverage data): a random key
    pose every 0.6 .. 1.5 s; legs random or standing, pelvis tilt moderate, heading drifting."""
    mid, half = RANGES.mean(-1), 0.5 * (RANGES[..., 1] - RANGES[..., 0])
    times = np.cumsum(np.r_[0.0, rng.uniform(0.6, 1.5, int(n / fps / 0.6) + 2)])
    keys = mid + rng.uniform(-0.8, 0.8, (times.size, *mid.shape)) * half
    keys[:, J["pelvis"]] = R(rng.uniform((-10, -30, -10), (35, 30, 10), (times.size, 3)))
    legs = [J[f"{s}_{j}"] for s in ("left", "right") for j in ("hip", "knee", "ankle", "foot")]
    standing = rng.uniform(size=times.size) < 0.5
    keys[np.ix_(standing, legs)] = flatten_feet(np.broadcast_to(base, keys.shape))[np.ix_(standing, legs)]
    keys[0] = base
    angles = keyframes(times, keys, np.arange(n) / fps)
    yaw = yaw0 + keyframes(times, np.cumsum(rng.normal(0, 0.4, times.size)), np.arange(n) / fps)
    return Track.grounded(angles, yaw)


# Action kinds: the event maker, and whether both soles stay flat on the ground throughout.
ACTIONS: dict[str, tuple[Callable[[np.random.Generator, np.ndarray], Event], bool]] = {
    "reach": (_reach, True), "wave": (_wave, True), "swing": (_swing, True), "punch": (_punch, True),
    "kick": (_kick, False), "squat": (_squat, True), "bend": (_bend, True),
}


def action(kind: str, n: int, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator) -> Track:
    """A track of repeated events of one action kind, standing pauses between them."""
    event, flat = ACTIONS[kind]
    angles, _ = _timeline(rng, n, fps, base, event)
    return Track.grounded(flatten_feet(angles) if flat else angles, yaw0)
