"""Pose vocabulary of the motion synthesiser: joint angles, human joint ranges, smooth curves.

A synthetic pose is an angle array ``(T, 22, 3)`` in radians, one ``(x, y, z)`` triple per SMPL joint,
each joint's local rotation being ``Ry(y) @ Rx(x) @ Rz(z)`` in SMPL's body frame (x left, y up,
z forward; every joint frame is aligned with it at rest). Angle arrays add and blend linearly, which
is what lets the generators layer gait, arm actions and style. Signs, for the left side:

- hip / shoulder x < 0 flexes the limb forward; knee x > 0 flexes the knee (shin goes back);
  ankle x < 0 is dorsiflexion (toes up); spine / neck x > 0 bends forward.
- hip z > 0 abducts the leg (outward); shoulder z = 0 is the T-pose arm, -80 deg hangs it down,
  > 0 raises it; elbow y < 0 flexes the elbow (forearm forward when the arm hangs).
- y twists a vertical segment about its own axis (leg, spine, head, hanging arm).

The right side mirrors the left: ``(x, -y, -z)``. Joint 0 is the pelvis posture relative to the
heading frame (x tilts forward, y turns left, z rolls); the heading itself is a separate yaw track.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS

J = {name: i for i, name in enumerate(SMPL_JOINTS)}
LEFT_RIGHT = [(J[n], J[n.replace("left_", "right_")]) for n in SMPL_JOINTS if n.startswith("left_")]
MIRROR = np.array([1.0, -1.0, -1.0])
ALIGN = Rotation.from_euler("x", 90, degrees=True)  # SMPL y-up body frame -> z-up world
GRAVITY = 9.81  # m/s^2

# Human joint ranges (degrees) of the left / central joints as (x, y, z) pairs (lo, hi); the right
# side is mirrored. Sources: clinical range-of-motion tables (AAOS norms), kept slightly inside
# them. Knees and elbows are hinges: knee x in 0..150, elbow flexion in 0..150 (elbow y -150..0).
_RANGES_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "pelvis": ((-25, 70), (-45, 45), (-20, 20)),
    "left_hip": ((-120, 30), (-40, 40), (-25, 60)),
    "spine1": ((-15, 35), (-20, 20), (-15, 15)),
    "left_knee": ((0, 150), (0, 0), (0, 0)),
    "spine2": ((-15, 35), (-20, 20), (-15, 15)),
    "left_ankle": ((-40, 50), (-15, 15), (-20, 20)),
    "spine3": ((-15, 35), (-20, 20), (-15, 15)),
    "left_foot": ((-50, 20), (0, 0), (0, 0)),
    "neck": ((-30, 40), (-40, 40), (-20, 20)),
    "left_collar": ((-10, 10), (-15, 15), (-10, 20)),
    "head": ((-20, 30), (-30, 30), (-15, 15)),
    "left_shoulder": ((-170, 60), (-60, 60), (-95, 100)),
    "left_elbow": ((0, 0), (-150, 0), (0, 0)),
    "left_wrist": ((-40, 40), (-60, 60), (-30, 30)),
}


def _ranges() -> np.ndarray:
    """(22, 3, 2) lower / upper angle of every joint (radians)."""
    out = np.zeros((NUM_JOINTS, 3, 2))
    for name, rng in _RANGES_DEG.items():
        out[J[name]] = np.radians(rng)
    for left, right in LEFT_RIGHT:
        mirrored = out[left] * MIRROR[:, None]
        out[right] = np.sort(mirrored, axis=1)
    return out


RANGES = _ranges()


@dataclass
class Track:
    """What a motion generator makes: body angles, heading, flight phases, supporting feet.

    ``yaw`` (T,) is the heading (rad, 0 faces world +x, counter-clockwise); ``airborne`` (T,) marks
    frames with no foot on the ground; ``air_speed`` (T,) is the forward speed (m/s, along the
    heading) during a flight, NaN where the flight keeps the speed it had on the ground;
    ``support`` (T, 2) says which feet (left, right) may carry the body (a gait's swing foot may
    not, however close to the ground it passes); ``root`` (T, 3), when the generator planned it, is
    the pelvis path (the synthesiser then takes its horizontal motion and flight heights from it).
    """

    angles: np.ndarray
    yaw: np.ndarray
    airborne: np.ndarray
    air_speed: np.ndarray
    support: np.ndarray
    root: np.ndarray | None = None

    @classmethod
    def grounded(cls, angles: np.ndarray, yaw: np.ndarray | float) -> Track:
        n = angles.shape[0]
        return cls(angles, np.broadcast_to(np.asarray(yaw, dtype=np.float64), (n,)).copy(),
                   np.zeros(n, dtype=bool), np.full(n, np.nan), np.ones((n, 2)))


def deg(**joints: tuple[float, float, float]) -> np.ndarray:
    """A (22, 3) angle array (radians) from degree triples given per joint name; others zero."""
    out = np.zeros((NUM_JOINTS, 3))
    for name, xyz in joints.items():
        out[J[name]] = np.radians(xyz)
    return out


def set_side(angles: np.ndarray, joint: str, left: np.ndarray, right: np.ndarray | None = None) -> None:
    """Write a left-side angle track (..., 3) into ``joint`` and its mirror (``right`` in left-side
    convention, the left track itself when None) into the right-side twin, in place."""
    angles[..., J[f"left_{joint}"], :] = left
    angles[..., J[f"right_{joint}"], :] = (left if right is None else right) * MIRROR


def mirror_pose(angles: np.ndarray) -> np.ndarray:
    """The left-right mirror image of a pose track (..., 22, 3): a right kick from a left one."""
    out = angles * MIRROR
    for left, right in LEFT_RIGHT:
        out[..., [left, right], :] = out[..., [right, left], :]
    return out


def clip_to_ranges(angles: np.ndarray) -> np.ndarray:
    """Angles clipped into the human joint ranges (the pelvis posture included)."""
    return np.clip(angles, RANGES[..., 0], RANGES[..., 1])


def to_quats(angles: np.ndarray) -> np.ndarray:
    """(..., 22, 3) angles -> (..., 22, 4) wxyz local rotations."""
    flat = angles.reshape(-1, 3)[:, [2, 0, 1]]
    quats = Rotation.from_euler("zxy", flat).as_quat(scalar_first=True)
    return quats.reshape(*angles.shape[:-1], 4)


def heading_rotation(yaw: np.ndarray, posture: np.ndarray) -> Rotation:
    """World rotation of a body-frame segment with ``posture`` (T, 3) angles under heading ``yaw`` (T,):
    the heading, y-up to z-up, then the posture."""
    local = Rotation.from_euler("zxy", posture[:, [2, 0, 1]])
    return Rotation.from_euler("z", (yaw + np.pi / 2)[:, None]) * ALIGN * local


def posed_quats(angles: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(T, 22, 4) wxyz rotations of a track clipped into the joint ranges: the pelvis's in the world
    (``heading_rotation``), every other joint's local."""
    angles = clip_to_ranges(angles)
    quats = to_quats(angles)
    quats[:, 0] = heading_rotation(yaw, angles[:, 0]).as_quat(scalar_first=True)
    return quats


def standing(rng: np.random.Generator) -> np.ndarray:
    """A relaxed standing pose (22, 3) with a little per-person variation: arms hanging, knees and
    elbows slightly bent, feet flat."""
    pose = deg(pelvis=(2, 0, 0), spine3=(2, 0, 0), neck=(-3, 0, 0), head=(3, 0, 0))
    set_side(pose, "hip", np.radians([-2, 3, 2]))
    set_side(pose, "knee", np.radians([4, 0, 0]))
    set_side(pose, "ankle", np.radians([-4, -3, -2]))
    set_side(pose, "shoulder", np.radians([-6, 0, -78]))
    set_side(pose, "elbow", np.radians([0, -14, 0]))
    pose += rng.normal(0, np.radians(2.0), pose.shape) * (RANGES[..., 1] > RANGES[..., 0])
    return flatten_feet(pose)


def flatten_feet(angles: np.ndarray, sides: tuple[str, ...] = ("left", "right")) -> np.ndarray:
    """Ankle pitch/roll set so that each sole of ``sides`` is parallel to the ground (small-angle sum
    of the sagittal and frontal angles along the leg), for poses whose feet stand flat."""
    out = angles.copy()
    pelvis = angles[..., J["pelvis"], :]
    for side in sides:
        hip, knee = angles[..., J[f"{side}_hip"], :], angles[..., J[f"{side}_knee"], :]
        ankle = out[..., J[f"{side}_ankle"], :]
        ankle[..., 0] = -(pelvis[..., 0] + hip[..., 0] + knee[..., 0])
        ankle[..., 2] = -(pelvis[..., 2] + hip[..., 2])
    return out


def periodic(points: list[tuple[float, float]], shift: float = 0.0) -> Callable[[np.ndarray], np.ndarray]:
    """A smooth periodic curve (period 1) through (phase, degrees) points, its values in radians;
    ``shift`` delays it by that fraction of the period. Call it with phases taken modulo 1."""
    pts = sorted(((p + shift) % 1.0, v) for p, v in points)
    x = np.array([p for p, _ in pts] + [1.0 + pts[0][0]])
    y = np.radians([v for _, v in pts] + [pts[0][1]])
    spline = CubicSpline(x, y, bc_type="periodic")
    return lambda phase: spline(x[0] + np.mod(phase - x[0], 1.0))


def keyframes(times: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shape-preserving smooth interpolation (no overshoot, so ranges hold) of key poses at times."""
    return PchipInterpolator(times, poses, axis=0, extrapolate=False)(np.clip(t, times[0], times[-1]))


def smooth_noise(rng: np.random.Generator, n: int, fps: float, shape: tuple[int, ...],
                 period_s: float, amplitude: float) -> np.ndarray:
    """Band-limited random wobble (n, *shape): keys every ``period_s`` joined smoothly."""
    times = np.arange(0.0, n / fps + 2 * period_s, period_s)
    keys = rng.normal(0.0, amplitude, (times.size, *shape))
    return CubicSpline(times, keys, axis=0)(np.arange(n) / fps)


def ease(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0..1 ramp of u in [0, 1] (zero velocity and acceleration at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)
