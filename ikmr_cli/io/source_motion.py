"""A skeleton animation as a BVH or ASF/AMC file holds it, and its forward kinematics.

The readers parse into :class:`SourceMotion`, the file's own skeleton in its own frame and length unit,
so that units, axes and the mapping onto SMPL (:mod:`ikmr_cli.io.rigs`) are worked out once for both
formats. Forward kinematics of the whole source tree gives every joint's world position, so that
unmapped joints (twist, share and finger bones, a second pelvis or neck link, a static reference root)
are composed into the mapped joints below them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SourceMotion:
    """A skeleton animation as parsed, in the file's own frame and length unit.

    The rest pose is every joint rotation at identity; ``offsets[k]`` is joint k's rest position
    relative to its parent (parents come before children), ``global_rot`` the joints' rotations in
    the file's world frame, ``root_pos`` joint 0's position per frame and ``translations[k]`` (T, 3)
    the local translation of a non-root joint with position channels, which replaces its offset.
    ``root_offset`` is the root's OFFSET along its position channels where those may hold the
    displacement from it (BVH writers differ): :func:`ikmr_cli.io.rigs.to_human_motion` adds it to the
    whole skeleton when that stands the feet nearer the file's floor (height 0 along the up axis).
    """

    names: tuple[str, ...]
    parents: np.ndarray  # (_J,) int, -1 for joint 0
    offsets: np.ndarray  # (_J, 3)
    global_rot: np.ndarray  # (T, _J, 3, 3)
    root_pos: np.ndarray  # (T, 3)
    fps: float
    translations: dict[int, np.ndarray] = field(default_factory=dict)
    root_offset: np.ndarray | None = None


def rest_positions(offsets: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Joint rest positions (_J, 3): offsets accumulated down the tree."""
    pos = offsets.astype(np.float64).copy()
    for k, p in enumerate(parents):
        if p >= 0:
            pos[k] += pos[p]
    return pos


def source_positions(src: SourceMotion) -> np.ndarray:
    """World joint positions (T, _J, 3) of the source skeleton in its own frame and unit: every joint's
    translation (offset, or its channels) turned by all its ancestors' rotations."""
    pos = np.empty(src.global_rot.shape[:2] + (3,))
    for k, p in enumerate(src.parents):
        if p < 0:
            pos[:, k] = src.root_pos
        elif k in src.translations:
            pos[:, k] = pos[:, p] + np.einsum("tij,tj->ti", src.global_rot[:, p], src.translations[k])
        else:
            pos[:, k] = pos[:, p] + src.global_rot[:, p] @ src.offsets[k]
    return pos
