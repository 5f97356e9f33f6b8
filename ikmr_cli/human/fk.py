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


def _human_fk_numpy(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``human_fk`` on numpy arrays: computed in float64, returned in the quaternions' float dtype."""
    dtype = quats.dtype if np.issubdtype(quats.dtype, np.floating) else np.float64
    q = np.asarray(quats, dtype=np.float64)
    if q.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"quats must be (..., {NUM_JOINTS}, 4), got {q.shape}")
    batch = q.shape[:-2]
    local = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(*batch, NUM_JOINTS, 3, 3)
    off = np.broadcast_to(np.asarray(offsets, dtype=np.float64), (*batch, NUM_JOINTS, 3))
    rots = np.empty_like(local)
    pos = np.empty((*batch, NUM_JOINTS, 3))
    rots[..., 0, :, :], pos[..., 0, :] = local[..., 0, :, :], np.asarray(root_pos, dtype=np.float64)
    for j in range(1, NUM_JOINTS):
        p = SMPL_PARENTS[j]
        pos[..., j, :] = pos[..., p, :] + (rots[..., p, :, :] @ off[..., j, :, None])[..., 0]
        rots[..., j, :, :] = rots[..., p, :, :] @ local[..., j, :, :]
    return pos.astype(dtype, copy=False), rots.astype(dtype, copy=False)
