"""Forward kinematics of the SMPL 22-joint body: world joint positions and global rotations.

Batched over any leading dims (frames, windows, clips). Torch in: float32 or float64 on any device.
numpy in gives numpy out (in the input's float dtype), computed in numpy float64 (scipy rotations, numpy products): on the CPU hot
path (one clip's features in the converter) torch's per-op overhead on these small arrays cost 10x.
The loop runs over the 22 joints of the chain only, never over frames.
"""

from __future__ import annotations

import numpy as np
import torch
from pytorch_kinematics.transforms import quaternion_to_matrix
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_PARENTS

Array = np.ndarray | torch.Tensor


def human_fk(quats: Array, root_pos: Array, offsets: Array) -> tuple[Array, Array]:
    """Joint world positions (..., 22, 3) and global rotations (..., 22, 3, 3).

    ``quats`` (..., 22, 4) wxyz are local rotations from the SMPL rest pose; ``quats[..., 0]`` is the
    root orientation, which (as in AMASS) already maps SMPL's y-up body frame into the z-up world.
    ``root_pos`` (..., 3) is the pelvis world position; ``offsets`` (22, 3), or broadcastable to
    (..., 22, 3), are each joint's rest position relative to its parent in the body frame
    (``offsets[0]`` is unused here).
    A joint sits at ``parent_pos + G_parent @ offset`` and turns by ``G = G_parent @ R_local``.
    """
    if isinstance(quats, np.ndarray):
        return _human_fk_numpy(quats, root_pos, offsets)
    q = torch.as_tensor(quats)
    if not q.is_floating_point():
        q = q.to(torch.float64)
    if q.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"quats must be (..., {NUM_JOINTS}, 4), got {tuple(q.shape)}")
    root = torch.as_tensor(root_pos, dtype=q.dtype, device=q.device)
    off = torch.as_tensor(offsets, dtype=q.dtype, device=q.device)
    batch = q.shape[:-2]
    local = quaternion_to_matrix(q.movedim(-2, 0))  # (22, ..., 3, 3): one contiguous block per joint
    off = off.movedim(-2, 0).unsqueeze(-1)  # (22, [...], 3, 1)
    rots = [local[0]]
    pos = [root.expand(*batch, 3)]
    for j in range(1, NUM_JOINTS):
        p = SMPL_PARENTS[j]
        pos.append(pos[p] + (rots[p] @ off[j]).squeeze(-1))
        rots.append(rots[p] @ local[j])
    return torch.stack(pos, dim=-2), torch.stack(rots, dim=-3)


def _span(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice where it is a run of consecutive indices, or one index repeated (a view that
    broadcasts over the run), instead of a gathered copy; else the index itself."""
    if np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    if np.all(index == index[0]):
        return slice(int(index[0]), int(index[0]) + 1)
    return index


def _levels() -> list[tuple[slice, slice | np.ndarray, slice]]:
    """Per depth below the pelvis, parents' depths first: the joints there (consecutive in SMPL's
    order), their parents (``_span``) and, of the joints there, those other joints hang from (also
    consecutive: positions below need only their rotations)."""
    depth = [0] * NUM_JOINTS
    for j in range(1, NUM_JOINTS):
        depth[j] = depth[SMPL_PARENTS[j]] + 1
    levels = []
    for d in range(1, max(depth) + 1):
        joints = np.flatnonzero(np.array(depth) == d)
        inner = joints[np.isin(joints, SMPL_PARENTS)]
        if not (np.all(np.diff(joints) == 1) and np.all(np.diff(inner) == 1)):
            raise AssertionError("the joints of a depth, and the parents among them, must be consecutive")
        levels.append((slice(int(joints[0]), int(joints[-1]) + 1), _span(np.array([SMPL_PARENTS[j] for j in joints])),
                       slice(int(inner[0]), int(inner[-1]) + 1) if len(inner) else slice(0, 0)))
    return levels


_LEVELS = _levels()


def joint_positions(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The joint world positions of ``human_fk`` (numpy in, numpy out), without forming its rotations'
    output array (nor the rotations of the joints no other joint hangs from)."""
    pos, _, batch, dtype = _chain_numpy(quats, root_pos, offsets, every_rotation=False)
    return np.ascontiguousarray(pos.transpose(2, 0, 1), dtype=dtype).reshape(*batch, NUM_JOINTS, 3)


def _human_fk_numpy(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``human_fk`` on numpy arrays: computed in float64, returned in the quaternions' float dtype."""
    pos, rots, batch, dtype = _chain_numpy(quats, root_pos, offsets)
    pos = np.ascontiguousarray(pos.transpose(2, 0, 1), dtype=dtype).reshape(*batch, NUM_JOINTS, 3)
    return pos, np.ascontiguousarray(rots.transpose(3, 0, 1, 2), dtype=dtype).reshape(*batch, NUM_JOINTS, 3, 3)


def _chain_numpy(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray, every_rotation: bool = True):
    """The chain in float64, component-major: positions (22, 3, N) and rotations (22, 3, 3, N) of the
    N = prod(batch) poses (``every_rotation`` False: only the rotations of joints that have children are
    filled), the batch shape and the output dtype (the quaternions' float dtype). The joints of one
    depth of the tree are composed together, each 3x3 product as three element-wise products of whole
    component rows summed in place, not a loop over frames of tiny matrix products (7 levels instead of
    21 joints; a level's joints and parents are views where they are consecutive)."""
    dtype = quats.dtype if np.issubdtype(quats.dtype, np.floating) else np.float64
    q = np.asarray(quats, dtype=np.float64)
    if q.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"quats must be (..., {NUM_JOINTS}, 4), got {q.shape}")
    batch = q.shape[:-2]
    n = int(np.prod(batch))
    local = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(n, NUM_JOINTS, 3, 3)
    local = np.ascontiguousarray(local.transpose(1, 2, 3, 0))  # (22, 3, 3, N)
    off = np.asarray(offsets, dtype=np.float64)
    if off.shape == (NUM_JOINTS, 3):
        off = off[..., None]  # (22, 3, 1): one skeleton for every frame
    else:
        off = np.broadcast_to(off, (*batch, NUM_JOINTS, 3)).reshape(n, NUM_JOINTS, 3).transpose(1, 2, 0)
    rots = np.empty_like(local)
    rots[0] = local[0]
    pos = np.empty((NUM_JOINTS, 3, n))
    pos[0] = np.broadcast_to(np.asarray(root_pos, dtype=np.float64), (*batch, 3)).reshape(n, 3).T
    scratch = np.empty((max(lv[0].stop - lv[0].start for lv in _LEVELS), 3, 3, n))
    for joints, parents, inner in _LEVELS:  # a joint sits at parent_pos + G_parent @ offset, turns by G_parent @ R_local
        g, o, at = rots[parents], off[joints], pos[joints]
        np.add(pos[parents], g[:, :, 0] * o[:, None, 0], out=at)
        at += g[:, :, 1] * o[:, None, 1]
        at += g[:, :, 2] * o[:, None, 2]
        if not every_rotation:
            if len(g) > 1:
                g = g[inner.start - joints.start:inner.stop - joints.start]
            joints = inner
        r, out = local[joints], rots[joints]
        tmp = scratch[: len(r)]
        np.multiply(g[:, :, 0, None], r[:, None, 0], out=out)
        out += np.multiply(g[:, :, 1, None], r[:, None, 1], out=tmp)
        out += np.multiply(g[:, :, 2, None], r[:, None, 2], out=tmp)
    return pos, rots, batch, dtype
