"""The HumanMotion record every reader produces and every consumer reads."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

# The 22 SMPL body joints that drive the robot (hands, jaw and eyes are ignored).
SMPL_JOINTS: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)
SMPL_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
NUM_JOINTS = len(SMPL_JOINTS)
# SMPL's rest body frame (+x left, +y up, +z forward) into the z-up world facing +x (+y left):
# the human's global root orientation when it stands at rest facing the G1's forward axis.
SMPL_REST_TO_WORLD = Rotation.from_matrix([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class PositionSource:
    """What a clip read from joint positions was, and what the reader assumed or derived for it.

    ``layout``: the keypoint set (``smpl22``, ``smpl24``, ``h36m17``, ``joint-map``); ``assumed``: the rate
    and axes taken as defaults, not read from the file (empty when the file or the options gave them);
    ``derived``: the SMPL joints placed from the others; ``bone_spread_m``: the largest standard deviation
    over the frames of one measured bone's length, and ``worst_bone`` that bone (``parent-child``);
    ``jitter_m`` the keypoints' estimated frame-to-frame noise and ``smoothed_s`` the window of the filter
    that took it out (0: none). The
    clip's rotations are derived from the positions (bone directions on one skeleton of median bone
    lengths), so there are no source twists to copy."""

    layout: str
    assumed: tuple[str, ...] = ()
    derived: tuple[str, ...] = ()
    bone_spread_m: float = 0.0
    worst_bone: str = ""
    jitter_m: float = 0.0
    smoothed_s: float = 0.0


@dataclass
class HumanMotion:
    """A human clip on the SMPL 22-joint topology, z-up world, metres, radians.

    ``quats[:, j]`` is joint j's rotation relative to its parent, measured from the SMPL rest pose
    (wxyz, SMPL's native y-up body frame as in AMASS); ``quats[:, 0]`` is the global orientation that
    maps the y-up body into the z-up world. ``root_pos`` is the pelvis joint's world position
    (for AMASS, ``trans + J_pelvis_rest``). ``offsets[j]`` is joint j's rest position relative to its
    parent in the SMPL body frame (``offsets[0]`` is the pelvis rest position in the model frame).
    ``positions`` is set where the clip came from joint positions (its rotations derived, see
    :class:`PositionSource`).
    """

    fps: float
    root_pos: np.ndarray  # (T, 3)
    quats: np.ndarray  # (T, 22, 4) wxyz
    offsets: np.ndarray  # (22, 3)
    source: str = ""
    format: str = ""
    gender: str = "neutral"
    betas: np.ndarray = field(default_factory=lambda: np.zeros(16))
    joints_present: tuple[str, ...] = SMPL_JOINTS
    positions: PositionSource | None = None  # set by the joint-position readers (io/positions.py)

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps
