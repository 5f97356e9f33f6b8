"""Foot contact on the scaled targets: feet the source plants stay planted and on the floor.

Contact comes from the scaled source (``metrics.foot_contact`` on each ankle's height above its
lowest point in the clip). During a contact run the ankle target holds the run's mean horizontal
position (the source's own drift is not copied) and the clip's lowest height, i.e. the floor (no
bobbing, and no stance foot left hovering where the source's floor is uneven); a short
linear ramp on both sides of a run blends into the free target, so the target never jumps. No ankle
target is lower than the clip's lowest planted height, so a foot is never asked to sink.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import SMPL_JOINTS, HumanMotion
from ikmr_cli.metrics import foot_contact
from ikmr_cli.teacher.scaling import FLOOR_BAND, KEY_JOINTS, floor_line, source_floor

RAMP_S = 0.1  # blend time on each side of a contact run

# The source's foot contacts (``source_contacts``): a foot enters stance when its ankle or its toe is
# within ENTER of that joint's floor and slower than ENTER's speed, and stays in it until neither is
# within EXIT (hysteresis: a foot hovering at one threshold does not flicker). Heights in m above the
# joint's own floor line (the ankle sits ~8 cm above the sole: its floor is its standing height), speeds
# in m/s of the joint, from positions low-passed over SPEED_SMOOTH_S; both for a body of the mean SMPL
# leg length and scaled with the clip's (so that a clip in another unit gets the same contacts).
ENTER = (0.03, 0.4)
EXIT = (0.06, 0.8)
SPEED_SMOOTH_S = 0.05
FOOT_JOINTS = {"ankle": ("left_ankle", "right_ankle"), "toe": ("left_foot", "right_foot")}


def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``[start, stop)`` frame ranges where ``mask`` (T,) is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _ramp_weights(frames: int, start: int, stop: int, ramp: int) -> np.ndarray:
    """1 inside ``[start, stop)``, falling linearly to 0 over ``ramp`` frames on each side."""
    t = np.arange(frames)
    gap = np.maximum(start - t, t - (stop - 1)).clip(min=0)
    return np.clip(1.0 - gap / (ramp + 1), 0.0, 1.0)


def source_contacts(joint_pos: np.ndarray, fps: float, leg: float = canonical.MEAN_LEG_M,
                    parts: tuple[str, ...] = ("ankle", "toe")) -> np.ndarray:
    """Left/right stance (T, 2) bool of a human clip from its joint positions (T, 22, 3), z up, in the
    unit of ``leg`` (its leg length, ``canonical.leg_length``): a foot is down when any of its ``parts``
    (``FOOT_JOINTS`` keys) is; ``("ankle",)`` gives heel contact, the flat-foot phase of a stance (the
    toe-off that follows is the toe's alone)."""
    conditions = [_part_conditions(joint_pos, fps, leg, part) for part in parts]
    return hysteresis(np.logical_or.reduce([c[0] for c in conditions]), np.logical_or.reduce([c[1] for c in conditions]))


def stance_and_heel(joint_pos: np.ndarray, fps: float, leg: float = canonical.MEAN_LEG_M) -> tuple[np.ndarray, np.ndarray]:
    """``source_contacts`` of both feet with every part and with the heel alone, each part's floor and
    speed computed once."""
    (heel_in, heel_stay), (toe_in, toe_stay) = (_part_conditions(joint_pos, fps, leg, p) for p in ("ankle", "toe"))
    return hysteresis(heel_in | toe_in, heel_stay | toe_stay), hysteresis(heel_in, heel_stay)


def _part_conditions(joint_pos: np.ndarray, fps: float, leg: float, part: str) -> tuple[np.ndarray, np.ndarray]:
    """Where one part of each foot may enter stance and where it may stay in it (T, 2) bool each."""
    scale = leg / canonical.MEAN_LEG_M
    joints = joint_pos[:, [SMPL_JOINTS.index(j) for j in FOOT_JOINTS[part]]]
    if part == "ankle":
        floor = source_floor(joint_pos[:, KEY_JOINTS], fps, band=FLOOR_BAND * scale)
    else:
        floor = floor_line(joints[..., 2].min(axis=1), fps, band=FLOOR_BAND * scale)
    h, v = (joints[..., 2] - floor[:, None]) / scale, _speed(joints, fps) / scale
    return (h <= ENTER[0]) & (v <= ENTER[1]), (h <= EXIT[0]) & (v <= EXIT[1])


def motion_contacts(motion: HumanMotion) -> np.ndarray:
    """``source_contacts`` of a clip (its joint positions by the clip's own forward kinematics)."""
    return source_contacts(canonical.joint_positions(motion), motion.fps, canonical.leg_length(motion.offsets))


def _speed(pos: np.ndarray, fps: float) -> np.ndarray:
    """Speed (T, F) of points (T, F, 3), from positions low-passed over ``SPEED_SMOOTH_S``."""
    if len(pos) < 2:
        return np.zeros(pos.shape[:2])
    smooth = gaussian_filter1d(pos, SPEED_SMOOTH_S * fps, axis=0, mode="nearest")
    return np.linalg.norm(np.gradient(smooth, 1.0 / fps, axis=0), axis=-1)


def hysteresis(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """On from a frame where ``enter`` holds until the first frame where ``stay`` does not (``enter``
    implies ``stay``), along axis 0; vectorised: on where the last enter is later than the last exit."""
    t = np.arange(len(enter)).reshape((-1,) + (1,) * (enter.ndim - 1))
    last_in = np.maximum.accumulate(np.where(enter, t, -1), axis=0)
    last_out = np.maximum.accumulate(np.where(~stay, t, -1), axis=0)
    return last_in > last_out


def plant_feet(ankle_pos: np.ndarray, fps: float, contact: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Planted ankle targets (T, F, 3) and the contact mask (T, F) from scaled ankles (T, F, 3); the mask
    is ``contact`` when given, else ``metrics.foot_contact`` on the ankles' heights (the teacher's)."""
    lowest = ankle_pos[..., 2].min(axis=0)
    if contact is None:
        contact = foot_contact(ankle_pos[..., 2] - lowest, fps)
    out = ankle_pos.copy()
    ramp = max(1, int(round(RAMP_S * fps)))
    for f in range(ankle_pos.shape[1]):
        for start, stop in contact_runs(contact[:, f]):
            w = _ramp_weights(len(out), start, stop, ramp)[:, None]
            run = ankle_pos[start:stop, f]
            held = np.append(run[:, :2].mean(axis=0), lowest[f])
            out[:, f] = w * held + (1.0 - w) * out[:, f]
    out[..., 2] = np.maximum(out[..., 2], lowest)
    return out, contact
