"""The left-right mirror image of a G1 trajectory, for augmenting training pairs.

The G1 is left-right symmetric (its roll limits mirror each other): mirroring through the world x-z
plane swaps each left joint with its right counterpart, negates the roll and yaw hinges (their axes
are x and z, which a reflection through the pelvis's x-z plane turns the other way), keeps the pitch
hinges, knees and elbows, negates the root's y and maps the root rotation R to M R M, M = diag(1, -1, 1).
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.robot.g1 import DOF_ORDER
from ikmr_cli.robot.motion import RobotMotion

_REFLECT = np.diag([1.0, -1.0, 1.0])


def _counterpart(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[len("left_"):]
    if name.startswith("right_"):
        return "left_" + name[len("right_"):]
    return name


@cache
def dof_mirror() -> tuple[np.ndarray, np.ndarray]:
    """(index (29,), sign (29,)): mirrored dof_pos = sign * dof_pos[:, index]."""
    index = np.array([DOF_ORDER.index(_counterpart(n)) for n in DOF_ORDER])
    sign = np.array([-1.0 if ("_roll_" in n or "_yaw_" in n) else 1.0 for n in DOF_ORDER])
    return index, sign


def mirror_robot(motion: RobotMotion) -> RobotMotion:
    """The mirror image of ``motion`` through the world x-z plane."""
    index, sign = dof_mirror()
    root_pos = np.asarray(motion.root_pos, dtype=np.float64) * np.array([1.0, -1.0, 1.0])
    rot = Rotation.from_quat(motion.root_quat, scalar_first=True).as_matrix()
    quat = Rotation.from_matrix(_REFLECT @ rot @ _REFLECT).as_quat(scalar_first=True)
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    return RobotMotion(fps=motion.fps, root_pos=root_pos, root_quat=quat, dof_pos=sign * motion.dof_pos[:, index],
                       source=motion.source)
