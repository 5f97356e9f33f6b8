"""The axes of a rig file: the rotation from its frame onto the project's z-up world.

Files are Y- or Z-up and face any way. The world frame is the one AMASS holds CMU captures in: up is
+z, the rest pose faces -y and its left is +x. Up is where the head is above the ankles over the clip,
forward the hip line crossed with up (at rest, else in the first frame), each snapped to the nearest
coordinate axis; a joint map's ``up_axis`` and ``forward_axis`` override them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ikmr_cli.human.canonical import unit
from ikmr_cli.io.naming import JOINT_INDEX, JointMap, Rig, parse_axis
from ikmr_cli.io.read_errors import MotionReadError
from ikmr_cli.io.source_motion import SourceMotion, rest_positions

_J = JOINT_INDEX
WORLD_UP = np.array([0.0, 0.0, 1.0])
WORLD_BASIS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # columns: left +x, up +z, forward -y
PARALLEL_COS = 0.5  # a forward axis whose |cos| with up exceeds this is not orthogonal to it
HIPS_OFF_UP_SIN = 0.5  # the hip line gives forward when more than 30 degrees off up (sin above this)


def snap(v: np.ndarray) -> np.ndarray:
    """The signed coordinate axis nearest to v."""
    out = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    out[k] = np.sign(v[k]) or 1.0
    return out


def world_rotation(path: Path, rig: Rig, src: SourceMotion, pos: np.ndarray, jm: JointMap | None,
                   use_rest: bool = True) -> np.ndarray:
    """Rotation (3, 3) from the file's frame to the z-up world: up -> +z, the rest pose's forward (the
    first frame's where the rest pose does not stand, ``use_rest`` False) -> -y (as AMASS holds CMU
    captures), left = up x forward -> +x."""
    idx = rig.index
    lh, rh = idx[_J["left_hip"]], idx[_J["right_hip"]]
    if jm is not None and jm.up_axis is not None:
        up = parse_axis(path, jm.up_axis, "up_axis")
    else:  # the head is above the ankles on average over the clip
        feet = 0.5 * (pos[:, idx[_J["left_ankle"]]] + pos[:, idx[_J["right_ankle"]]])
        up = snap(unit(pos[:, idx[_J["head"]]] - feet).mean(0))
    if jm is not None and jm.forward_axis is not None:
        fwd = parse_axis(path, jm.forward_axis, "forward_axis")
        if abs(fwd @ up) > PARALLEL_COS:
            raise MotionReadError(f"{path}: forward_axis {jm.forward_axis!r} is not orthogonal to the up axis")
    else:  # left x up at rest, else in the first frame
        rest = rest_positions(src.offsets, src.parents)
        fwd = np.zeros(3)
        lefts = [rest[lh] - rest[rh]] if use_rest else []
        for left in lefts + [pos[0, lh] - pos[0, rh]]:
            f = np.cross(left, up)
            if np.linalg.norm(f) > HIPS_OFF_UP_SIN * np.linalg.norm(left) > 0:
                fwd = snap(f)
                break
        if not fwd.any():
            fwd = snap(np.cross(up, snap(np.roll(up, 1))))  # no usable hips: any axis orthogonal to up
    src_basis = np.stack([np.cross(up, fwd), up, fwd], axis=1)  # columns: left, up, forward
    return WORLD_BASIS @ src_basis.T
