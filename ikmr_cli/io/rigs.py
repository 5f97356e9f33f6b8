"""Skeleton rigs (BVH, ASF/AMC) onto the SMPL 22-joint topology: a parsed :class:`SourceMotion` as a
:class:`HumanMotion`, so that any rig a naming scheme or joint map covers feeds the same pipeline.

The steps, each in its own module: which source joint is which SMPL joint (:mod:`ikmr_cli.io.naming`),
the skeleton's world positions (:mod:`ikmr_cli.io.source_motion`), its length unit
(:mod:`ikmr_cli.io.rig_units`), its axes (:mod:`ikmr_cli.io.rig_axes`) and the SMPL joints' rotations
whatever the rig's rest pose (:mod:`ikmr_cli.io.rest_alignment`). Here they are put together: offsets
are the SMPL mean skeleton (or the user's body model), the root path is scaled by the leg-length ratio
SMPL / source so that steps match, and a BVH root's reading of its channels is settled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS, HumanMotion
from ikmr_cli.human.skeleton import BodyModelError, leg_length, rest_joints, rest_offsets
from ikmr_cli.io.naming import JOINT_INDEX, JointMap, resolve_rig
from ikmr_cli.io.read_errors import MotionReadError
from ikmr_cli.io.rest_alignment import chains, global_rotations, rest_corrections, rest_stands
from ikmr_cli.io.rig_axes import WORLD_UP, world_rotation
from ikmr_cli.io.rig_units import source_unit
from ikmr_cli.io.source_motion import SourceMotion, rest_positions, source_positions

_J = JOINT_INDEX
JOINT_APART = 1e-3  # two source joints nearer than this fraction of the mean leg length are one point
GROUND_QUANTILE = 0.05  # the feet's floor: their lowest height over the lowest twentieth of frames


def _root_reading(pos: np.ndarray, idx: np.ndarray, offset: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The root OFFSET where the root's channels are displacements from it (the reading that stands the
    feet nearer height 0, their floor at GROUND_QUANTILE), else zero."""
    feet = [idx[_J[n]] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot") if idx[_J[n]] >= 0]
    ground = float(np.quantile((pos[:, feet] @ up).min(axis=1), GROUND_QUANTILE))
    return offset if abs(ground + offset @ up) < abs(ground) else np.zeros(3)


def _leg_lengths(path: Path, pos_m: np.ndarray, idx: np.ndarray) -> list[float]:
    """Mean hip-knee plus knee-ankle length (m) of the left and the right leg over the clip."""
    def bone(a: str, b: str) -> float:
        return float(np.linalg.norm(pos_m[:, idx[_J[b]]] - pos_m[:, idx[_J[a]]], axis=-1).mean())
    legs = [bone(f"{s}_hip", f"{s}_knee") + bone(f"{s}_knee", f"{s}_ankle") for s in ("left", "right")]
    if min(legs) <= 0:
        raise MotionReadError(f"{path}: the legs of the skeleton have no length")
    return legs


def to_human_motion(path: Path, src: SourceMotion, *, fmt: str, joint_map: JointMap | None = None,
                    unit_scale: float | None = None, body_model: str | Path | None = None) -> HumanMotion:
    """Map a parsed rig onto the SMPL topology (see the module docstring) as a :class:`HumanMotion`.

    ``unit_scale`` is the file's own statement of its unit (ASF); the joint map's overrides it, and
    without either the unit is detected from the skeleton's height. The reference pose is the joint
    map's ``reference_pose``, else the rest pose where it stands like SMPL's, else the motion.
    """
    rig = resolve_rig(path, src.names, joint_map)
    idx = np.asarray(rig.index)
    try:
        offsets = rest_offsets("neutral", None, body_model)
    except BodyModelError:
        raise
    except ValueError as err:
        raise MotionReadError(f"{path}: {err}") from err
    if joint_map is not None and joint_map.unit_scale is not None:
        unit_scale = joint_map.unit_scale
    if unit_scale is None:
        unit_scale = source_unit(path, src, idx)
    pos = source_positions(src)
    pos_m = pos * unit_scale
    legs = _leg_lengths(path, pos_m, idx)
    eps = JOINT_APART * float(np.mean(legs))
    chain = chains(idx, pos_m, eps)
    smpl_rest = rest_joints(offsets)
    src_rest = rest_positions(src.offsets, src.parents) * unit_scale
    reference = joint_map.reference_pose if joint_map is not None else None
    if reference is None:
        reference = "rest" if rest_stands(idx, chain, src_rest, smpl_rest, eps) else "motion"
    world = world_rotation(path, rig, src, pos, joint_map, use_rest=reference == "rest")
    up = world.T @ WORLD_UP  # the file's up axis
    if src.root_offset is not None:
        pos_m += _root_reading(pos_m, idx, src.root_offset * unit_scale, up)
    corr = rest_corrections(idx, chain, src_rest, smpl_rest) if reference == "rest" else None
    glob = global_rotations(src, idx, pos_m, chain, smpl_rest, corr, up)
    local = np.empty_like(glob)
    local[:, 0] = world @ glob[:, 0]
    parents = np.asarray(SMPL_PARENTS[1:])
    local[:, 1:] = np.swapaxes(glob[:, parents], -1, -2) @ glob[:, 1:]
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(-1, NUM_JOINTS, 4)
    scale = leg_length(offsets) / float(np.mean(legs))
    root = pos_m[:, idx[0]] @ world.T * scale
    present = tuple(SMPL_JOINTS[j] for j in np.flatnonzero(idx >= 0))
    return HumanMotion(fps=src.fps, root_pos=root, quats=quats, offsets=offsets, source=str(path),
                       format=f"{fmt}:{rig.name}", joints_present=present)
