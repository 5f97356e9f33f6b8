"""The three skeleton graphs of the model and how they map onto each other.

- human level: the 22 SMPL joints plus a ``root_motion`` node (height, velocity, yaw rate);
- robot level: the 29 G1 hinges, the ``pelvis`` (floating-base orientation) and ``root_motion``;
- primal: the skeleton both pool down to (eq. 4). The G1 hinges group into the human limbs
  (hip 3, knee 1, ankle 2, waist 3, shoulder 3, elbow 1, wrist 3), which makes the two skeletons
  homeomorphic; SMPL's spine, neck and head pool into the waist, collar into shoulder, toe into ankle.
"""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.model import features as ft
from ikmr_cli.model.graph import Skeleton
from ikmr_cli.robot import g1

PRIMAL = Skeleton(
    names=("pelvis", "root_motion", "left_hip", "left_knee", "left_ankle", "right_hip", "right_knee",
           "right_ankle", "waist", "left_shoulder", "left_elbow", "left_wrist", "right_shoulder",
           "right_elbow", "right_wrist"),
    parents=(-1, 0, 0, 2, 3, 0, 5, 6, 0, 8, 9, 10, 8, 12, 13),
)

HUMAN = Skeleton(names=(*SMPL_JOINTS, "root_motion"), parents=(*SMPL_PARENTS, 0))

# SMPL joint -> primal node.
HUMAN_TO_PRIMAL: dict[str, str] = {
    "pelvis": "pelvis", "root_motion": "root_motion",
    "left_hip": "left_hip", "left_knee": "left_knee", "left_ankle": "left_ankle", "left_foot": "left_ankle",
    "right_hip": "right_hip", "right_knee": "right_knee", "right_ankle": "right_ankle",
    "right_foot": "right_ankle",
    "spine1": "waist", "spine2": "waist", "spine3": "waist", "neck": "waist", "head": "waist",
    "left_collar": "left_shoulder", "left_shoulder": "left_shoulder", "left_elbow": "left_elbow",
    "left_wrist": "left_wrist",
    "right_collar": "right_shoulder", "right_shoulder": "right_shoulder", "right_elbow": "right_elbow",
    "right_wrist": "right_wrist",
}

# G1 limb (primal node) -> its hinges, in dof order; pelvis and root_motion are the robot's extra nodes.
ROBOT_LIMBS: dict[str, tuple[str, ...]] = {
    f"{side}_{limb}": tuple(f"{side}_{limb}_{axis}_joint" for axis in axes)
    for side in ("left", "right")
    for limb, axes in (("hip", ("pitch", "roll", "yaw")), ("ankle", ("pitch", "roll")),
                       ("shoulder", ("pitch", "roll", "yaw")), ("wrist", ("roll", "pitch", "yaw")))
} | {
    "left_knee": ("left_knee_joint",), "right_knee": ("right_knee_joint",),
    "left_elbow": ("left_elbow_joint",), "right_elbow": ("right_elbow_joint",),
    "waist": ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"),
}

_ROBOT_NAMES = (*g1.DOF_ORDER, "pelvis", "root_motion")


def _robot_parents() -> tuple[int, ...]:
    """Each hinge's parent is the previous hinge of its chain, or the hinge/pelvis its limb hangs from."""
    attach = {"left_hip": "pelvis", "right_hip": "pelvis", "waist": "pelvis",
              "left_knee": "left_hip", "left_ankle": "left_knee", "right_knee": "right_hip",
              "right_ankle": "right_knee", "left_shoulder": "waist", "right_shoulder": "waist",
              "left_elbow": "left_shoulder", "left_wrist": "left_elbow", "right_elbow": "right_shoulder",
              "right_wrist": "right_elbow"}
    index = {n: i for i, n in enumerate(_ROBOT_NAMES)}
    parents = [-1] * len(_ROBOT_NAMES)
    for limb, hinges in ROBOT_LIMBS.items():
        up = attach[limb]
        prev = "pelvis" if up == "pelvis" else ROBOT_LIMBS[up][-1]
        for h in hinges:
            parents[index[h]] = index[prev]
            prev = h
    parents[index["root_motion"]] = index["pelvis"]
    return tuple(parents)


ROBOT = Skeleton(names=_ROBOT_NAMES, parents=_robot_parents())


def human_groups() -> list[int]:
    """Primal node of every human-level node."""
    return [PRIMAL.names.index(HUMAN_TO_PRIMAL[n]) for n in HUMAN.names]


def robot_groups() -> list[int]:
    """Primal node of every robot-level node (each hinge exactly once, via ROBOT_LIMBS)."""
    limb_of = {h: limb for limb, hinges in ROBOT_LIMBS.items() for h in hinges}
    limb_of |= {"pelvis": "pelvis", "root_motion": "root_motion"}
    return [PRIMAL.names.index(limb_of[n]) for n in ROBOT.names]


def human_channel_nodes() -> np.ndarray:
    """Human-level node of each of the HUMAN_DIM feature channels."""
    nodes = np.empty(ft.HUMAN_DIM, dtype=np.int64)
    nodes[ft.H_ROT] = np.repeat(np.arange(NUM_JOINTS), 6)
    nodes[ft.H_HEIGHT:] = HUMAN.names.index("root_motion")
    return nodes


def robot_channel_nodes() -> np.ndarray:
    """Robot-level node of each of the ROBOT_DIM feature channels."""
    nodes = np.full(ft.ROBOT_DIM, ROBOT.names.index("root_motion"), dtype=np.int64)
    nodes[ft.R_DOF] = np.arange(ft.NUM_DOF)
    nodes[ft.R_ROT] = ROBOT.names.index("pelvis")
    return nodes


@cache
def robot_static() -> np.ndarray:
    """Robot-level static input (31, 3): each hinge's body offset from its parent body at rest, the
    pelvis's rest position, and zero for root_motion (from the project's G1 MJCF)."""
    model = g1.load_mj_model(scene=False)
    out = np.zeros((ROBOT.size, 3), dtype=np.float32)
    for i, name in enumerate(g1.DOF_ORDER):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        out[i] = model.body_pos[model.jnt_bodyid[jid]]
    out[ROBOT.names.index("pelvis")] = model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")]
    return out


def describe() -> dict:
    """The skeletons and groupings as plain data, for the checkpoint card."""
    return {
        "primal": {"names": list(PRIMAL.names), "parents": list(PRIMAL.parents)},
        "human": {"names": list(HUMAN.names), "parents": list(HUMAN.parents), "to_primal": human_groups()},
        "robot": {"names": list(ROBOT.names), "parents": list(ROBOT.parents), "to_primal": robot_groups(),
                  "offsets": robot_static().round(6).tolist()},
    }
