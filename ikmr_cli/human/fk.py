"""Forward kinematics of the SMPL 22-joint body: world joint positions and global rotations.

Batched over any leading dims (frames, windows, clips). Torch in: float32 or float64 on any device.
numpy in gives numpy out (in the input's float dtype), computed in float64: the local rotations as
scipy gives them and the chain, each in one compiled pass over the frames (numba; on the CPU hot
path, one clip's features in the converter, torch's per-op overhead on these small arrays cost 10x,
numpy's whole-array products 3x).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit
from pytorch_kinematics.transforms import quaternion_to_matrix

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_PARENTS
from ikmr_cli.jit import JIT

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


_PARENTS = np.asarray(SMPL_PARENTS)
# The joints other joints hang from: positions alone need only their rotations.
_INNER = np.isin(np.arange(NUM_JOINTS), _PARENTS[1:])


def joint_positions(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The joint world positions of ``human_fk`` (numpy in, numpy out), without forming its rotations'
    output array (nor the rotations of the joints no other joint hangs from)."""
    pos, _, batch, dtype = _chain_numpy(quats, root_pos, offsets, _INNER)
    return pos.astype(dtype, copy=False).reshape(*batch, NUM_JOINTS, 3)


def _human_fk_numpy(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``human_fk`` on numpy arrays: computed in float64, returned in the quaternions' float dtype."""
    pos, rots, batch, dtype = _chain_numpy(quats, root_pos, offsets, np.ones(NUM_JOINTS, bool))
    return (pos.astype(dtype, copy=False).reshape(*batch, NUM_JOINTS, 3),
            rots.astype(dtype, copy=False).reshape(*batch, NUM_JOINTS, 3, 3))


def _chain_numpy(quats: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray, turned: np.ndarray):
    """The chain in float64: positions (N, 22, 3) and rotations (N, 22, 3, 3) of the N = prod(batch)
    poses (only the joints ``turned`` (22,) bool selects get their rotations), the batch shape and the
    output dtype (the quaternions' float dtype). The local rotations are scipy's (``_local_matrices``);
    the chain is one compiled pass over the frames (``_chain``)."""
    dtype = quats.dtype if np.issubdtype(quats.dtype, np.floating) else np.float64
    q = np.asarray(quats, dtype=np.float64)
    if q.shape[-2:] != (NUM_JOINTS, 4):
        raise ValueError(f"quats must be (..., {NUM_JOINTS}, 4), got {q.shape}")
    batch = q.shape[:-2]
    n = int(np.prod(batch))
    local = _local_matrices(np.ascontiguousarray(q.reshape(-1, 4)))
    if local is None:
        raise ValueError("Found zero norm quaternions in `quat`.")
    local = local.reshape(n, NUM_JOINTS, 3, 3)
    off = np.asarray(offsets, dtype=np.float64)
    off = off[None] if off.shape == (NUM_JOINTS, 3) else np.broadcast_to(off, (*batch, NUM_JOINTS, 3)).reshape(n, NUM_JOINTS, 3)
    root = np.broadcast_to(np.asarray(root_pos, dtype=np.float64), (*batch, 3)).reshape(n, 3)
    pos, rots = _chain(local, np.ascontiguousarray(root), np.ascontiguousarray(off), _PARENTS, turned)
    return pos, rots, batch, dtype


@njit(**JIT)
def _local_matrices(q: np.ndarray) -> np.ndarray | None:
    """Rotation matrices (N, 3, 3) of wxyz quaternions (N, 4), normalised first: scipy's
    ``Rotation(xyzw, normalize=True).as_matrix()`` bit for bit (its norm, a sum of the squares in x, y,
    z, w order, and its products), without its copies; None where a quaternion has no length (which
    scipy refuses)."""
    out = np.empty((q.shape[0], 3, 3))
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        if norm == 0.0:
            return None
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        x2, y2, z2, w2 = x * x, y * y, z * z, w * w
        xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw)
        out[i, 1, 0], out[i, 1, 1], out[i, 1, 2] = 2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw)
        out[i, 2, 0], out[i, 2, 1], out[i, 2, 2] = 2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2
    return out


@njit(**JIT)
def _chain(local: np.ndarray, root: np.ndarray, off: np.ndarray, parents: np.ndarray, turned: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (N, 22, 3) and rotations (N, 22, 3, 3) of local rotations (N, 22, 3, 3), root
    positions (N, 3) and offsets (1 or N, 22, 3), parents listed before children: a joint sits at
    ``parent_pos + G_parent @ offset`` and turns by ``G_parent @ R_local`` (only where ``turned``), every
    sum of products in index order (what numpy's element-wise products summed one after the other give)."""
    n, joints = local.shape[0], local.shape[1]
    pos = np.empty((n, joints, 3))
    rots = np.empty_like(local)
    for f in range(n):
        o = 0 if off.shape[0] == 1 else f
        for i in range(3):
            pos[f, 0, i] = root[f, i]
            for k in range(3):
                rots[f, 0, i, k] = local[f, 0, i, k]
        for j in range(1, joints):
            p = parents[j]
            for i in range(3):
                pos[f, j, i] = (pos[f, p, i] + rots[f, p, i, 0] * off[o, j, 0] + rots[f, p, i, 1] * off[o, j, 1]
                                + rots[f, p, i, 2] * off[o, j, 2])
            if turned[j]:
                for i in range(3):
                    for k in range(3):
                        rots[f, j, i, k] = (rots[f, p, i, 0] * local[f, j, 0, k] + rots[f, p, i, 1] * local[f, j, 1, k]
                                            + rots[f, p, i, 2] * local[f, j, 2, k])
    return pos, rots
