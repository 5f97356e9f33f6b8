"""Human keypoints scaled to G1 proportions, segment by segment, from the two rest skeletons.

Each key body of the G1 is paired with one SMPL joint. A keypoint's scaled position is its scaled
parent's position plus the human bone vector times that segment's length ratio (G1 rest length over
SMPL rest length), so bone directions are the human's and bone lengths the robot's. The pelvis is
the scaled root: the human pelvis position times the leg-length ratio (pelvis-to-ankle rest distance
of the G1 over the human's), so the root height and the stride both shrink to the robot's size.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numba import njit

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.human.skeleton import rest_joints
from ikmr_cli.jit import JIT
from ikmr_cli.robot.g1 import KEY_BODIES

FLOOR_BAND = 0.1  # m: a window whose lowest ankle is this far above the clip's lowest is off the floor


@dataclass(frozen=True)
class KeyPoint:
    """One G1 key body (``robot.g1.KEY_BODIES``) paired with one SMPL joint; ``parent`` is the
    keypoint its scaled segment hangs from (shoulders hang from the pelvis: the pelvis-to-shoulder
    vector is one segment, so a bending spine moves them without a spine model on the robot)."""

    name: str
    joint: str
    parent: str | None

    @property
    def body(self) -> str:
        return KEY_BODIES[self.name]


KEYPOINTS: tuple[KeyPoint, ...] = (
    KeyPoint("pelvis", "pelvis", None),
    KeyPoint("left_hip", "left_hip", "pelvis"),
    KeyPoint("left_knee", "left_knee", "left_hip"),
    KeyPoint("left_ankle", "left_ankle", "left_knee"),
    KeyPoint("right_hip", "right_hip", "pelvis"),
    KeyPoint("right_knee", "right_knee", "right_hip"),
    KeyPoint("right_ankle", "right_ankle", "right_knee"),
    KeyPoint("torso", "spine3", "pelvis"),
    KeyPoint("left_shoulder", "left_shoulder", "pelvis"),
    KeyPoint("left_elbow", "left_elbow", "left_shoulder"),
    KeyPoint("left_wrist", "left_wrist", "left_elbow"),
    KeyPoint("right_shoulder", "right_shoulder", "pelvis"),
    KeyPoint("right_elbow", "right_elbow", "right_shoulder"),
    KeyPoint("right_wrist", "right_wrist", "right_elbow"),
)
KEY_NAMES: tuple[str, ...] = tuple(k.name for k in KEYPOINTS)
KEY_LINKS: tuple[str, ...] = tuple(k.body for k in KEYPOINTS)
KEY_JOINTS: np.ndarray = np.array([SMPL_JOINTS.index(k.joint) for k in KEYPOINTS])
KEY_PARENTS: np.ndarray = np.array([-1 if k.parent is None else KEY_NAMES.index(k.parent) for k in KEYPOINTS])


@dataclass(frozen=True)
class Scaling:
    """Per-keypoint segment length ratios (G1 / human) and the root's leg-length ratio."""

    segment_ratio: np.ndarray  # (K,), entry 0 (pelvis) unused
    leg_ratio: float


def human_rest_positions(offsets: np.ndarray) -> np.ndarray:
    """World positions (22, 3) of the SMPL joints at rest, pelvis at the origin, facing +x."""
    joints = rest_joints(offsets)
    return SMPL_REST_TO_WORLD.apply(joints - joints[0])


@lru_cache(maxsize=8)  # one per model: the converter scales every clip of a dataset against the same G1
def g1_rest_positions(model: mujoco.MjModel) -> np.ndarray:
    """World positions (K, 3) of the key bodies with every joint at zero (legs straight); read-only."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    pos = np.stack([data.body(b).xpos.copy() for b in KEY_LINKS])
    pos.flags.writeable = False
    return pos


def _leg_length(pos: np.ndarray, pelvis: int, ankles: tuple[int, int]) -> float:
    return float(np.mean([np.linalg.norm(pos[a] - pos[pelvis]) for a in ankles]))


def compute_scaling(offsets: np.ndarray, model: mujoco.MjModel) -> Scaling:
    """Length ratios between the G1's rest key bodies and the human's rest joints (no tuned tables)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    return _scaling(offsets.tobytes(), model)


@lru_cache(maxsize=256)  # one skeleton per dataset subject: computed once each
def _scaling(offsets: bytes, model: mujoco.MjModel) -> Scaling:
    offsets = np.frombuffer(offsets).reshape(-1, 3)
    human = human_rest_positions(offsets)[KEY_JOINTS]
    robot = g1_rest_positions(model)
    child = np.arange(1, len(KEYPOINTS))
    ratio = np.ones(len(KEYPOINTS))
    ratio[child] = np.linalg.norm(robot[child] - robot[KEY_PARENTS[child]], axis=-1) / np.linalg.norm(
        human[child] - human[KEY_PARENTS[child]], axis=-1
    )
    ankles = (KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle"))
    leg = _leg_length(robot, 0, ankles) / _leg_length(human, 0, ankles)
    return Scaling(segment_ratio=ratio, leg_ratio=leg)


@lru_cache(maxsize=8)  # one per model, like g1_rest_positions
def g1_ankle_height(model: mujoco.MjModel) -> float:
    """Height (m) of the G1's ankle key body above its lowest foot collision point, joints at zero."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    ankle = KEY_LINKS[KEY_NAMES.index("left_ankle")]
    foot = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(ankle).id]
    sole = min(data.geom_xpos[g, 2] - model.geom_size[g, 0] for g in foot)  # horizontal capsules
    return float(data.body(ankle).xpos[2] - sole)


def source_floor(human_pos: np.ndarray, fps: float, band: float = FLOOR_BAND) -> np.ndarray:
    """The source's floor height (T,) under the human, m: a straight line fitted to the lowest ankle
    height of each 1 s window (every window of walking, standing or jumping holds a planted foot),
    leaving out windows more than ``band`` (m) above the clip's lowest (standing on a box, climbing).

    Mocap floors drift: on several clips the standing ankle rises 3-7 cm from start to end. A single
    constant would leave the late stance feet hovering once the clip is grounded by its lowest point.
    """
    lower = human_pos[:, [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")], 2].min(axis=1)
    return floor_line(lower, fps, band)


def floor_line(lower: np.ndarray, fps: float, band: float = FLOOR_BAND) -> np.ndarray:
    """``source_floor`` of any lowest-point height track (T,): the line through its 1 s window minima."""
    return floor_lines(np.asarray(lower)[:, None], fps, band)[:, 0]


def floor_lines(lower: np.ndarray, fps: float, band: float = FLOOR_BAND) -> np.ndarray:
    """``floor_line`` of each column of ``lower`` (T, M), M tracks' lines (T, M) from one pass over
    their windows; each column's line is the one ``floor_line`` gives it alone."""
    n, tracks = lower.shape
    minima, at = _window_minima(np.asarray(lower, dtype=np.float64), max(1, int(round(fps))))
    out = np.empty((n, tracks))
    for m in range(tracks):
        lowest = minima[m].min()
        floor = minima[m] <= lowest + band
        if np.count_nonzero(floor) < 3:  # too few floor windows to tell a slope from the motion
            out[:, m] = lowest
            continue
        # the least-squares line through the floor windows' minima, at the frames they fall on; np.mean's
        # sum and division, in Python floats (the same IEEE operations without numpy's scalar overhead)
        x, y = at[m, floor], minima[m, floor]
        x_mean, y_mean = float(x.sum()) / len(x), float(y.sum()) / len(y)
        dx = x - x_mean
        slope = float(np.dot(dx, y - y_mean)) / float(np.dot(dx, dx))
        out[:, m] = y_mean + slope * (np.arange(n) - x_mean)
    return out


@njit(**JIT)
def _window_minima(lower: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Each track's minimum over each ``window`` frames of ``lower`` (T, M) (the last window the frames
    left) and the frame it falls on, as ``argmin`` picks it (the first lowest, the first NaN), as (M, W)
    arrays, one contiguous row a track."""
    n, tracks = lower.shape
    count = -(-n // window)
    minima, at = np.empty((tracks, count)), np.empty((tracks, count))
    for m in range(tracks):
        for w in range(count):
            where = w * window
            best = lower[where, m]
            for i in range(where + 1, min(n, where + window)):
                if np.isnan(best):
                    break
                if lower[i, m] < best or np.isnan(lower[i, m]):
                    best, where = lower[i, m], i
            minima[m, w], at[m, w] = best, where
    return minima, at


def ground_shift(human_pos: np.ndarray, fps: float, scaling: Scaling, model: mujoco.MjModel) -> np.ndarray:
    """Vertical shift (T,) m for the scaled root so that a standing foot has the G1's ankle height.

    Scaling the pelvis height by the leg ratio also scales the human's ankle height above the floor
    (~9 cm) while the G1's ankle sits ~3.5 cm above its sole: without this shift the scaled feet hang
    below the reachable range and the clip floats once grounded. The human's standing ankle height
    comes from the data (``source_floor``), so a source floor off z = 0 or drifting is absorbed.
    """
    return g1_ankle_height(model) - scaling.leg_ratio * source_floor(human_pos, fps)


def scale_positions(
    human_pos: np.ndarray, root_pos: np.ndarray, scaling: Scaling, shift: float | np.ndarray = 0.0
) -> np.ndarray:
    """Scaled keypoints (T, K, 3) from human keypoints (T, K, 3) and the pelvis position (T, 3); the root
    is scaled by the leg ratio and raised by ``shift`` (m, scalar or (T,), see ``ground_shift``)."""
    dtype = np.asarray(human_pos).dtype
    human_pos = np.asarray(human_pos, dtype=np.float64)
    shift = np.broadcast_to(np.asarray(shift, dtype=np.float64), (len(human_pos),))
    out = _scaled(human_pos, np.asarray(root_pos, dtype=np.float64), scaling.leg_ratio, shift,
                  scaling.segment_ratio, KEY_PARENTS)
    return out.astype(dtype, copy=False)


@njit(**JIT)
def _scaled(human_pos: np.ndarray, root_pos: np.ndarray, leg_ratio: float, shift: np.ndarray,
            ratio: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """``scale_positions``' chain (keypoints listed parents before children), each keypoint's
    ``parent + ratio * (human - human parent)`` as numpy's whole-array steps round it, in one compiled
    pass over the frames."""
    out = np.empty_like(human_pos)
    for t in range(human_pos.shape[0]):
        for c in range(3):
            out[t, 0, c] = root_pos[t, c] * leg_ratio
        out[t, 0, 2] += shift[t]
        for k in range(1, human_pos.shape[1]):
            p = parents[k]
            for c in range(3):
                out[t, k, c] = out[t, p, c] + ratio[k] * (human_pos[t, k, c] - human_pos[t, p, c])
    return out


def human_keypoints(motion: HumanMotion) -> tuple[np.ndarray, np.ndarray]:
    """The human's key joints: world positions (T, K, 3) and global rotations (T, K, 3, 3)."""
    pos, rot = human_fk(
        np.asarray(motion.quats, dtype=np.float64), np.asarray(motion.root_pos, dtype=np.float64), motion.offsets
    )
    return pos[:, KEY_JOINTS], rot[:, KEY_JOINTS]


def keypoint_targets(joint_pos: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray, fps: float,
                     model: mujoco.MjModel) -> np.ndarray:
    """The teacher's targets (T, K, 3) from the human's joint positions (T, 22, 3): keypoints scaled to
    the G1, the root raised so that a standing foot has the G1's ankle height, no ankle below it."""
    pos = np.take(joint_pos, KEY_JOINTS, axis=1)  # take: a fraction of the time of indexing a middle axis
    scaling = compute_scaling(offsets, model)
    scaled = scale_positions(pos, root_pos, scaling, ground_shift(pos, fps, scaling, model))
    # The floor: a scaled ankle below the G1's ankle height would put the sole into the ground.
    for ankle in (KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")):
        np.maximum(scaled[:, ankle, 2], g1_ankle_height(model), out=scaled[:, ankle, 2])
    return scaled


def scaled_keypoints(motion: HumanMotion, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Scaled keypoint positions (T, K, 3) (``keypoint_targets``) and the human's key-joint global
    rotations (T, K, 3, 3)."""
    pos, rot = human_fk(
        np.asarray(motion.quats, dtype=np.float64), np.asarray(motion.root_pos, dtype=np.float64), motion.offsets
    )
    return keypoint_targets(pos, motion.root_pos, motion.offsets, motion.fps, model), rot[:, KEY_JOINTS]
