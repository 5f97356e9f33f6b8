"""The keypoint sets joint-position files come in, their axes, and the same motion written in them.

- ``smpl22`` / ``smpl24``: SMPL joint order (HumanML3D ``new_joints`` and what text-to-motion models
  write: MDM, MoMask, T2M-GPT, MotionGPT); SMPL-24 adds the hands (left_hand, right_hand).
- ``h36m17``: Human3.6M's 17 keypoints as 3D pose lifters write them (VideoPose3D, MotionBERT,
  PoseFormer): pelvis, right leg (hip, knee, foot = ankle), left leg, spine, thorax, neck/nose, head,
  left arm (shoulder, elbow, wrist), right arm. On SMPL's joints: the spine is spine2, the thorax the
  neck and the neck/nose the head; the head (its top) has no SMPL joint and is not read. Human3.6M has
  no spine1, spine3, collars or toes: they are derived (``io.position_fit``).
- Any other keypoint set: a joint map's positions form (``io.positions``).

A file's axes: its up axis (signed, "y" by default as in HumanML3D), turned onto the z-up world with the
next axis in x, y, z order forward; the heading does not matter downstream (the network's features and
the teacher's first frame follow the body's own heading).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, HumanMotion
from ikmr_cli.io.naming import JOINT_INDEX, parse_axis
from ikmr_cli.io.position_fit import HAND_OFFSETS

HANDS = ("left_hand", "right_hand")
# The head's top above the SMPL head joint (SMPL body frame, m): where ``positions_array`` writes
# Human3.6M's head keypoint (read back by nothing: the top of the head moves no robot joint).
HEAD_TOP_OFFSET = np.array([0.0, 0.12, 0.02])


@dataclass(frozen=True)
class Layout:
    """A keypoint set: ``joints[i]`` is the SMPL joint (or hand) column i holds, None: not read."""

    name: str
    title: str
    joints: tuple[str | None, ...]

    @property
    def count(self) -> int:
        return len(self.joints)


LAYOUTS: dict[str, Layout] = {layout.name: layout for layout in (
    Layout("smpl22", "SMPL-22 (HumanML3D new_joints)", SMPL_JOINTS),
    Layout("smpl24", "SMPL-24 (SMPL joints with hands)", SMPL_JOINTS + HANDS),
    Layout("h36m17", "Human3.6M-17", ("pelvis", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
                                      "left_ankle", "spine2", "neck", "head", None, "left_shoulder", "left_elbow",
                                      "left_wrist", "right_shoulder", "right_elbow", "right_wrist")),
)}
BY_COUNT: dict[int, str] = {layout.count: name for name, layout in LAYOUTS.items()}
HUMANML3D_FPS = 20.0
HUMANML3D_UP = "y"


def file_axes(path: Path, up_axis: str) -> np.ndarray:
    """The rotation (3, 3) from a file's axes into the z-up world: its up axis onto +z, the next axis of
    x, y, z onto +x (for "y": the file's +z, HumanML3D's facing, onto the world's +x)."""
    up = parse_axis(path, up_axis, "up_axis")
    i = int(np.flatnonzero(up)[0])
    forward = np.eye(3)[(i + 1) % 3]
    return np.stack([forward, np.cross(up, forward), up])


def positions_array(motion: HumanMotion, layout: str, up_axis: str = HUMANML3D_UP) -> np.ndarray:
    """The clip's joints (T, J, 3) in ``layout``, in a file's axes with ``up_axis`` up, at the clip's rate:
    forward kinematics of its own skeleton (the hands and Human3.6M's head top turned with the wrists and
    the head)."""
    pos, rot = human_fk(np.asarray(motion.quats, dtype=np.float64), np.asarray(motion.root_pos, dtype=np.float64),
                        motion.offsets)
    index = JOINT_INDEX
    extra = {hand: pos[:, index[w]] + rot[:, index[w]] @ off
             for hand, w, off in zip(HANDS, ("left_wrist", "right_wrist"), HAND_OFFSETS, strict=True)}
    top = pos[:, index["head"]] + rot[:, index["head"]] @ HEAD_TOP_OFFSET
    columns = [pos[:, index[j]] if j in index else extra[j] if j is not None else top for j in LAYOUTS[layout].joints]
    world = np.stack(columns, axis=1)
    return world @ file_axes(Path(layout), up_axis)
