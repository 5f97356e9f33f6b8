"""The collar bones within the range a body holds them, for the network's inputs.

A collar bone (collar -> shoulder joint) moves little against the chest: on every real capture in the
shared motion set (CMU BVH, ASF/AMC, the CC3 studio rig, ReActIdle, the AMASS-layout fits but one) it
stays within 30 degrees of the mean SMPL skeleton's rest direction, measured in a chest frame built from
the spine3 -> neck axis and the collar-to-collar line. One SMPL fit (the AMASS-layout CMU 131_03) swings
both collar bones 100-110 degrees off it, shoulders drawn down to the chest, which puts the shoulders'
features 17-26 standard deviations outside the training data and the network's arms 10-12 cm off. A
cartwheel, whose body turns through every orientation, keeps its collar bones within 18 degrees.

``held_clavicles`` moves a shoulder joint whose collar bone leaves the ``CONE_DEG`` cone back onto the
cone (the nearest direction on it, the bone's length kept); every other joint stays where it is, so the
elbows and wrists the network is asked to reach are the source's. Within the cone nothing changes.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ikmr_cli.human.canonical import _J, dot, norm, orthonormal_frame, symmetric_rest_joints, unit

CONE_DEG = 35.0  # above the largest angle of any real capture measured (30.4 degrees)
# (collar, shoulder) of the left and the right side
_BONES = ((_J["left_collar"], _J["left_shoulder"]), (_J["right_collar"], _J["right_shoulder"]))


def chest_frame(pos: np.ndarray) -> np.ndarray:
    """Orthonormal (..., 3, 3) with columns (up: spine3 -> neck, left: right collar -> left collar made
    normal to up, their cross product) from joint positions (..., 22, 3)."""
    up = pos[..., _J["neck"], :] - pos[..., _J["spine3"], :]
    left = pos[..., _J["left_collar"], :] - pos[..., _J["right_collar"], :]
    return orthonormal_frame(up, left)


@cache
def rest_directions() -> np.ndarray:
    """Unit collar bones (2, 3) of the mean SMPL skeleton at rest in its chest frame, left then right;
    made left-right symmetric first, so that the rule gives a mirrored clip the mirror image."""
    symmetric = symmetric_rest_joints()
    frame = chest_frame(symmetric)
    dirs = np.stack([unit(symmetric[s] - symmetric[c]) @ frame for c, s in _BONES])
    dirs.flags.writeable = False
    return dirs


def held_clavicles(pos: np.ndarray, cone_deg: float = CONE_DEG) -> np.ndarray:
    """Joint positions (T, 22, 3) with each shoulder joint whose collar bone lies more than ``cone_deg``
    from its rest direction (chest frame) moved onto the cone; ``pos`` itself when none does."""
    given, pos = pos, np.asarray(pos, dtype=np.float64)
    frame = chest_frame(pos)
    cos_cone, sin_cone = np.cos(np.radians(cone_deg)), np.sin(np.radians(cone_deg))
    out = None
    for (collar, shoulder), rest in zip(_BONES, rest_directions(), strict=True):
        bone = pos[:, shoulder] - pos[:, collar]
        local = np.einsum("tij,ti->tj", frame, bone)  # the bone in chest coordinates
        length = norm(local)
        cos = dot(local, rest) / np.maximum(length, 1e-9)
        far = (cos[:, 0] < cos_cone) & (length[:, 0] > 1e-9)
        if not far.any():
            continue
        if out is None:
            out = pos.copy()
        # the nearest direction on the cone: rest turned toward the bone by the cone's angle
        across = unit(local[far] - dot(local[far], rest) * rest)
        held = length[far] * (cos_cone * rest + sin_cone * across)
        out[far, shoulder] = pos[far, collar] + np.einsum("tij,tj->ti", frame[far], held)
    return given if out is None else out
