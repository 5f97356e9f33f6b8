"""What every source agrees on: joint world positions, bone lengths, and a pelvis frame built from them.

Readers differ in how they encode a pose (rest pose, bone axes, twist, units), but after forward
kinematics of the source's own skeleton they agree on where the joints are. The network's inputs are
therefore built from positions only (``model/features.py``); this module gives the pieces:

- ``joint_positions``: world joint positions (T, 22, 3) of a clip.
- ``canonical_offsets``: the mean SMPL rest skeleton's bone directions with the source's bone lengths,
  the same for any rest pose or bone axis convention (the network's static skeleton input S_A).
- ``pelvis_frame``: the pelvis orientation (T, 3, 3) from the hip and spine joint positions, expressed
  in SMPL's body convention (x left, y up, z forward) so that it plays the role of AMASS's root
  orientation without depending on how the source encoded it.
- ``mirror_positions`` / ``mirror_offsets``: the left-right mirror image, for augmentation.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ikmr_cli.human import fk
from ikmr_cli.human.motion import SMPL_JOINTS, SMPL_PARENTS, HumanMotion
from ikmr_cli.human.skeleton import rest_joints, rest_offsets

_J = {n: i for i, n in enumerate(SMPL_JOINTS)}
PARENTS = np.asarray(SMPL_PARENTS)
# Each joint's left-right counterpart (itself on the midline).
MIRROR = np.array([_J[n.replace("left_", "\0").replace("right_", "left_").replace("\0", "right_")] for n in SMPL_JOINTS])
_LEG_CHAINS = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))
_EPS = 1e-9
MEAN_LEG_M = 0.8955  # ``leg_length`` of the mean neutral SMPL skeleton


def joint_positions(motion: HumanMotion) -> np.ndarray:
    """World joint positions (T, 22, 3) float64: forward kinematics of the clip on its own skeleton (for a
    clip read from joint positions: the positions on the clip's one skeleton of median bone lengths)."""
    return fk.joint_positions(np.asarray(motion.quats, dtype=np.float64), motion.root_pos, motion.offsets)


def bone_lengths(offsets: np.ndarray) -> np.ndarray:
    """Length (22,) of each joint's bone from its parent (entry 0, the pelvis, is 0)."""
    lengths = np.linalg.norm(np.asarray(offsets, dtype=np.float64), axis=-1)
    lengths[0] = 0.0
    return lengths


def leg_length(offsets: np.ndarray) -> float:
    """Mean over the two legs of hip + thigh + shank bone lengths (pelvis to ankle along the bones), m:
    the unit the network's positions and root motion are measured in (independent of the rest pose)."""
    lengths = bone_lengths(offsets)
    return float(np.mean([sum(lengths[_J[j]] for j in chain) for chain in _LEG_CHAINS]))


@cache
def mean_offsets() -> np.ndarray:
    """The mean neutral SMPL skeleton's offsets (22, 3), read-only."""
    off = rest_offsets("neutral")
    off.flags.writeable = False
    return off


def canonical_offsets(offsets: np.ndarray) -> np.ndarray:
    """(22, 3) float32: the mean SMPL rest bone directions scaled to the source's bone lengths."""
    return offsets_at_lengths(bone_lengths(offsets)).astype(np.float32)


def offsets_at_lengths(lengths: np.ndarray) -> np.ndarray:
    """Offsets (22, 3) float64: the mean SMPL rest bone directions at bone ``lengths`` (22,) (entry 0 the
    mean skeleton's pelvis rest position)."""
    mean = mean_offsets()
    out = unit(mean) * lengths[:, None]
    out[0] = mean[0]
    return out


def norm(v: np.ndarray) -> np.ndarray:
    """Lengths (..., 1) of 3-vectors (..., 3): ``np.linalg.norm`` over the last axis with ``keepdims``,
    the same sum in the same order (x^2 + y^2 + z^2), as whole-array products rather than a reduction
    of three elements a row (four times faster on a clip's joints)."""
    return np.sqrt(dot(v, v))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products (..., 1) of 3-vectors (..., 3): ``np.sum(a * b, axis=-1, keepdims=True)``'s sum."""
    ab = a * b
    return (ab[..., 0] + ab[..., 1] + ab[..., 2])[..., None]


def unit(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis (0 stays 0)."""
    return v / np.maximum(norm(v), _EPS)


def orthonormal_frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Orthonormal (..., 3, 3) with columns (primary, secondary made normal to it, their cross product)."""
    first = unit(primary)
    second = unit(secondary - dot(secondary, first) * first)
    return np.stack([first, second, np.cross(first, second)], axis=-1)


def _frame_axes(pos: np.ndarray) -> np.ndarray:
    """Orthonormal (..., 3, 3) with columns (left, up, forward) from hip and spine1 positions (..., 22, 3)."""
    left = pos[..., _J["left_hip"], :] - pos[..., _J["right_hip"], :]
    up = pos[..., _J["spine1"], :] - 0.5 * (pos[..., _J["left_hip"], :] + pos[..., _J["right_hip"], :])
    return orthonormal_frame(left, up)


@cache
def symmetric_rest_joints() -> np.ndarray:
    """The mean SMPL skeleton's rest joints (22, 3) in SMPL's body frame, made left-right symmetric (the
    mean shape's sides differ by up to 1 cm): frames and directions taken from it give a mirrored clip
    the mirror image of the clip's. Read-only."""
    joints = rest_joints(np.array(mean_offsets()))
    symmetric = 0.5 * (joints + joints[MIRROR] * np.array([-1.0, 1.0, 1.0]))
    symmetric.flags.writeable = False
    return symmetric


@cache
def _rest_frame() -> np.ndarray:
    """The (left, up, forward) frame of the mean SMPL skeleton at rest, in SMPL's body frame (near
    identity), from the symmetric skeleton (the mean shape's asymmetry tilts the frame by 2 degrees):
    otherwise a mirrored clip's frame would not be the mirror image of the clip's, and mirrored training
    pairs would carry a heading offset."""
    frame = _frame_axes(symmetric_rest_joints())
    frame.flags.writeable = False
    return frame


def pelvis_frame(pos: np.ndarray) -> np.ndarray:
    """Pelvis orientation (T, 3, 3) body -> world from joint positions (T, 22, 3), in SMPL's body
    convention: at rest, facing +x in a z-up world, it equals the AMASS root orientation."""
    return _frame_axes(np.asarray(pos, dtype=np.float64)) @ _rest_frame().T


def bone_directions(pos: np.ndarray) -> np.ndarray:
    """Unit vectors (T, 21, 3) from each non-root joint's parent to the joint, world frame (0 where a
    bone has no length)."""
    bones = pos[:, 1:] - np.take(pos, PARENTS[1:], axis=1)  # take: half the time of indexing a middle axis
    length = norm(bones)
    return np.divide(bones, length, out=np.zeros_like(bones), where=length > 1e-6)


def mirror_positions(pos: np.ndarray) -> np.ndarray:
    """The left-right mirror image of world positions (..., 22, 3) through the world x-z plane."""
    out = np.asarray(pos)[..., MIRROR, :].copy()
    out[..., 1] *= -1.0
    return out


def mirror_offsets(offsets: np.ndarray) -> np.ndarray:
    """The mirrored skeleton's offsets (22, 3): left and right bones swapped, the body's x (left) negated."""
    out = np.asarray(offsets)[MIRROR].copy()
    out[:, 0] *= -1.0
    return out

