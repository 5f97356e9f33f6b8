"""Batched G1 forward kinematics in torch (any leading batch shape, float32/float64, CPU or CUDA).

The chain is read straight from the compiled MjModel (``body_pos``, ``body_quat``, ``jnt_axis``), so the
result equals MuJoCo's ``xpos``/``xquat`` (float64: ~1e-15 m; float32: ~1e-6 m).

pytorch-kinematics 0.10.0 was tried first and cannot be used here: its MJCF parser compiles the model
but then looks every joint up in ``JOINT_TYPE_MAP``, keyed by ``mujoco.mjtJoint`` members, and under
mujoco 3.17 ``joint.type[0]`` is a numpy int32 that does not compare equal to them. Loading the G1
fails with ``KeyError: np.int32(0)`` (the free joint) and, rooted at the pelvis
(``build_chain_from_mjcf(xml, body="pelvis")``), with ``KeyError: np.int32(3)`` (the first hinge).
Only its ``transforms`` module is used.

Speed: each step of the chain is a polynomial in the parent's world quaternion q. Composing with a
hinge's local rotation ``off ⊗ (cos θ/2, sin θ/2·axis)`` is linear in q, and rotating the child's fixed
offset ``q ⊗ (0, v) ⊗ q̄`` is quadratic in q, so both are small constant matrices (built once from
``pytorch_kinematics.transforms``) applied to q's components (or their pairwise products). State is
kept component-major ((4, N) per body), and the bodies at one depth of the tree are composed in one
batched product, so that every operation is a batched GEMM or a contiguous element-wise op (10
levels instead of 29 bodies for the G1); the result is differentiable (the decoder's FK loss needs
gradients). Measured on the 2 shared CPU cores, batch 65536, float32, all 30 bodies: ~0.7M frames/s (2 threads, light load), against
~0.1M frames/s for the same chain written with ``quaternion_raw_multiply``/``quaternion_to_matrix``
per body on (N, 4) arrays.
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path

import mujoco
import numpy as np
import torch
from numba import njit
from pytorch_kinematics import transforms as tf

from ikmr_cli import paths
from ikmr_cli.errors import InputError
from ikmr_cli.jit import JIT, fma
from ikmr_cli.robot.g1 import G1Spec, load_mj_model, spec_from_model


class G1Kinematics:
    """World poses of every G1 body from root pose (wxyz) and the 29 joint angles in ``DOF_ORDER``.

    Bodies hang on one hinge each or are fixed to their parent (e.g. a head or sensor link).
    """

    def __init__(
        self,
        xml: str | Path | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        model = load_mj_model(xml, scene=False)
        self.spec: G1Spec = spec_from_model(model, Path(xml) if xml is not None else paths.G1_XML)
        self.device = torch.device(device)
        self.dtype = dtype
        self.body_names: tuple[str, ...] = self.spec.body_names
        self._build(model)

    def _build(self, model: mujoco.MjModel) -> None:
        """Per body below the pelvis (MJCF order, parents first): parent, dof index, constant maps."""
        xml = self.spec.xml
        if model.body_jntnum[1] != 1 or model.jnt_type[model.body_jntadr[1]] != mujoco.mjtJoint.mjJNT_FREE:
            raise InputError(f"{xml}: the first body must carry the free joint")
        dof_index = {name: i for i, name in enumerate(self.spec.joint_names)}
        fixed = len(dof_index)  # a fixed body reads the zero column appended to dof_pos
        parents, dofs, axes = [], [], []
        for b in range(2, model.nbody):
            name, jid = model.body(b).name, model.body_jntadr[b]
            if model.body_jntnum[b] > 1 or model.body_parentid[b] < 1:
                raise InputError(f"{xml}: body {name!r} must hang below the pelvis on one hinge or none")
            if jid >= 0 and np.any(model.jnt_pos[jid] != 0.0):
                raise InputError(f"{xml}: hinge {model.joint(jid).name!r} is off its body origin")
            parents.append(int(model.body_parentid[b] - 1))
            dofs.append(dof_index[model.joint(jid).name] if jid >= 0 else fixed)
            axes.append(model.jnt_axis[jid] if jid >= 0 else np.zeros(3))
        # Bodies at the same depth below the pelvis are composed together (one batched product per level).
        depth = [0]
        for p in parents:
            depth.append(depth[p] + 1)  # parents are body indices (0: the pelvis)
        depth, parent = np.array(depth[1:]), np.array(parents)
        levels = [np.flatnonzero(depth == d) for d in range(1, depth.max() + 1)]  # joint indices per level
        row = np.zeros(len(parents) + 1, dtype=int)  # each body's row in its level's stacked state
        for members in levels:
            row[members + 1] = np.arange(len(members))
        as_tensor = partial(torch.as_tensor, device=self.device)
        self._levels = [(as_tensor(m), as_tensor(row[parent[m]])) for m in levels]
        self._order = as_tensor(np.argsort(np.concatenate([[0], *[m + 1 for m in levels]])))  # back to body order
        self._dof = torch.tensor(dofs, device=self.device)
        f64 = torch.float64
        off_quat = torch.tensor(model.body_quat[2:], dtype=f64)
        axis_quat = torch.nn.functional.pad(torch.tensor(np.array(axes), dtype=f64), (1, 0))
        self._compose = torch.cat(
            [
                _right_product_matrix(off_quat),
                _right_product_matrix(tf.quaternion_raw_multiply(off_quat, axis_quat)),
            ],
            dim=1,
        ).to(self.device, self.dtype)  # (J,8,4): cos part, sin part
        self._rotate = rotation_quadratic(torch.tensor(model.body_pos[2:], dtype=f64)).to(
            self.device, self.dtype
        )
        # The same constants as numpy arrays for ``poses`` (on the CPU, in this dtype).
        self._np = {"parent": parent, "dof": self._dof.cpu().numpy(),
                    "compose": self._compose.cpu().numpy(), "rotate": self._rotate.cpu().numpy()}

    def body_index(self, name: str) -> int:
        return self.body_names.index(name)

    def tensor(self, x: np.ndarray | torch.Tensor) -> torch.Tensor:
        """An array as a tensor on this kinematics' device and dtype."""
        return torch.as_tensor(x, device=self.device, dtype=self.dtype)

    def forward(
        self, root_pos: torch.Tensor, root_quat: torch.Tensor, dof_pos: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(…,3), (…,4) wxyz, (…,29) -> body positions (…,B,3) and orientations (…,B,4) wxyz."""
        lead, ndof = dof_pos.shape[:-1], len(self.spec.joint_names)
        if dof_pos.shape[-1] != ndof or root_pos.shape != (*lead, 3) or root_quat.shape != (*lead, 4):
            raise InputError(
                f"G1 FK wants root_pos (...,3), root_quat (...,4), dof_pos (...,{ndof}); got "
                f"{tuple(root_pos.shape)}, {tuple(root_quat.shape)}, {tuple(dof_pos.shape)}"
            )
        n = lead.numel()
        half = 0.5 * torch.nn.functional.pad(dof_pos.reshape(n, ndof), (0, 1))[:, self._dof].T  # (J,N)
        cos, sin = torch.cos(half), torch.sin(half)
        q_root = root_quat.reshape(n, 4).T
        quat = (q_root / torch.linalg.vector_norm(q_root, dim=0))[None]  # (L,4,N): the bodies of one level
        pos = root_pos.reshape(n, 3).T[None]  # (L,3,N)
        poss, quats = _chain(pos, quat, cos, sin, self._levels, self._compose, self._rotate)
        bodies = len(self.body_names)
        pos = torch.cat(poss)[self._order].permute(2, 0, 1).contiguous().reshape(*lead, bodies, 3)
        quat = torch.cat(quats)[self._order].permute(2, 0, 1).contiguous().reshape(*lead, bodies, 4)
        return pos, quat

    def poses(self, root_pos: np.ndarray, root_quat: np.ndarray, dof_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``forward`` on numpy arrays, in this dtype on the CPU (not differentiable): the same chain in
        one compiled pass over the frames (``_poses``; at a clip's few hundred frames torch's and numpy's
        per-op overhead was most of the time), the half angles' sines and cosines numpy's."""
        c = self._np
        dtype = c["compose"].dtype
        lead, ndof = dof_pos.shape[:-1], len(self.spec.joint_names)
        n = int(np.prod(lead))
        dof = np.asarray(dof_pos, dtype=dtype).reshape(n, ndof)
        half = 0.5 * np.concatenate([dof, np.zeros((n, 1), dtype)], axis=1).T[c["dof"]]  # (J,N)
        root_quat = np.ascontiguousarray(np.asarray(root_quat, dtype=dtype).reshape(n, 4).T)
        root_pos = np.ascontiguousarray(np.asarray(root_pos, dtype=dtype).reshape(n, 3).T)
        pos, quat = _poses(root_pos, root_quat, np.cos(half), np.sin(half), c["parent"], c["compose"], c["rotate"])
        bodies = len(self.body_names)
        return (np.ascontiguousarray(pos.transpose(2, 0, 1)).reshape(*lead, bodies, 3),
                np.ascontiguousarray(quat.transpose(2, 0, 1)).reshape(*lead, bodies, 4))


@njit(**JIT)
def _poses(root_pos: np.ndarray, root_quat: np.ndarray, cos: np.ndarray, sin: np.ndarray, parent: np.ndarray,
           compose: np.ndarray, rotate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body positions (B, 3, N) and wxyz orientations (B, 4, N) of root poses (3, N), (4, N) and the
    hinges' half-angle cosines and sines (J, N), body j + 1 on ``parent[j]`` (parents first), with
    ``forward``'s constant maps: ``_chain``'s arithmetic body by body over all frames (the frames in
    vector lanes: each body's constants are read into scalars before its loops over the frames, which
    then only load the parent's rows and store the body's), its matrix products summed as the BLAS
    kernels that numpy calls sum them (one fused multiply-add after another), so that a frame comes out
    as numpy's chain gave it."""
    n, joints = root_pos.shape[1], parent.shape[0]
    pos = np.empty((joints + 1, 3, n), root_pos.dtype)
    quat = np.empty((joints + 1, 4, n), root_pos.dtype)
    for f in range(n):
        w, x, y, z = root_quat[0, f], root_quat[1, f], root_quat[2, f], root_quat[3, f]
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        quat[0, 0, f], quat[0, 1, f], quat[0, 2, f], quat[0, 3, f] = w / norm, x / norm, y / norm, z / norm
        pos[0, 0, f], pos[0, 1, f], pos[0, 2, f] = root_pos[0, f], root_pos[1, f], root_pos[2, f]
    for j in range(joints):
        p = parent[j]
        q0, q1, q2, q3 = quat[p, 0], quat[p, 1], quat[p, 2], quat[p, 3]
        for i in range(3):
            r, base, out = _row16(rotate[j, i]), pos[p, i], pos[j + 1, i]
            for f in range(n):
                out[f] = base[f] + _quadratic(r, q0[f], q1[f], q2[f], q3[f])
        c = compose[j]
        c0, c1, c2, c3, c4, c5, c6, c7 = (_row4(c[0]), _row4(c[1]), _row4(c[2]), _row4(c[3]), _row4(c[4]),
                                          _row4(c[5]), _row4(c[6]), _row4(c[7]))
        o0, o1, o2, o3, cj, sj = quat[j + 1, 0], quat[j + 1, 1], quat[j + 1, 2], quat[j + 1, 3], cos[j], sin[j]
        for f in range(n):
            a0, a1, a2, a3 = q0[f], q1[f], q2[f], q3[f]
            o0[f] = cj[f] * _linear(c0, a0, a1, a2, a3) + sj[f] * _linear(c4, a0, a1, a2, a3)
            o1[f] = cj[f] * _linear(c1, a0, a1, a2, a3) + sj[f] * _linear(c5, a0, a1, a2, a3)
            o2[f] = cj[f] * _linear(c2, a0, a1, a2, a3) + sj[f] * _linear(c6, a0, a1, a2, a3)
            o3[f] = cj[f] * _linear(c3, a0, a1, a2, a3) + sj[f] * _linear(c7, a0, a1, a2, a3)
    return pos, quat


@njit(inline="always")
def _row4(row: np.ndarray) -> tuple:
    return row[0], row[1], row[2], row[3]


@njit(inline="always")
def _row16(row: np.ndarray) -> tuple:
    return (row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8], row[9], row[10], row[11],
            row[12], row[13], row[14], row[15])


@njit(inline="always")
def _linear(c: tuple, q0: float, q1: float, q2: float, q3: float) -> float:
    """A row of 4 (``_row4``) times q, summed as BLAS sums it."""
    return fma(c[3], q3, fma(c[2], q2, fma(c[1], q1, c[0] * q0)))


@njit(inline="always")
def _quadratic(r: tuple, q0: float, q1: float, q2: float, q3: float) -> float:
    """A row of 16 (``_row16``) times q's pairwise products (q_i q_k, i-major), summed as BLAS sums it."""
    acc = r[0] * (q0 * q0)
    acc = fma(r[1], q0 * q1, acc)
    acc = fma(r[2], q0 * q2, acc)
    acc = fma(r[3], q0 * q3, acc)
    acc = fma(r[4], q1 * q0, acc)
    acc = fma(r[5], q1 * q1, acc)
    acc = fma(r[6], q1 * q2, acc)
    acc = fma(r[7], q1 * q3, acc)
    acc = fma(r[8], q2 * q0, acc)
    acc = fma(r[9], q2 * q1, acc)
    acc = fma(r[10], q2 * q2, acc)
    acc = fma(r[11], q2 * q3, acc)
    acc = fma(r[12], q3 * q0, acc)
    acc = fma(r[13], q3 * q1, acc)
    acc = fma(r[14], q3 * q2, acc)
    return fma(r[15], q3 * q3, acc)


def _chain(pos, quat, cos, sin, levels, compose, rotate) -> tuple[list, list]:
    """Every level's body positions (L,3,N) and orientations (L,4,N) below the root's (``pos``, ``quat``:
    (1,3,N), (1,4,N)), torch tensors or numpy arrays alike: per level the parents' states gathered, the
    hinge composed (``compose``, mixed by the half angles' ``cos``/``sin``) and the offsets rotated (``rotate``
    on the quaternion's pairwise products)."""
    quats, poss = [quat], [pos]
    n = quat.shape[-1]
    for members, parent_row in levels:
        qp = quat[parent_row]
        pairs = (qp[:, :, None] * qp[:, None]).reshape(len(members), 16, n)
        r = compose[members] @ qp
        pos = pos[parent_row] + rotate[members] @ pairs
        quat = cos[members, None] * r[:, :4] + sin[members, None] * r[:, 4:]
        quats.append(quat)
        poss.append(pos)
    return poss, quats


def _right_product_matrix(b: torch.Tensor) -> torch.Tensor:
    """(J,4) -> (J,4,4) matrices M with M @ a = a ⊗ b: column i is e_i ⊗ b."""
    basis = torch.eye(4, dtype=b.dtype)
    return tf.quaternion_raw_multiply(basis[None, :, :], b[:, None, :]).transpose(1, 2)


def rotation_quadratic(v: torch.Tensor) -> torch.Tensor:
    """(J,3) -> (J,3,16) matrices W with W @ (q_i q_k)_{i,k} = q ⊗ (0, v) ⊗ q̄, by polarisation of
    ``quaternion_apply`` (a homogeneous quadratic form in q with symmetric matrix S)."""
    basis = torch.eye(4, dtype=v.dtype)
    pair_sum = (basis[:, None, :] + basis[None, :, :]).reshape(16, 4)
    single = tf.quaternion_apply(basis[None], v[:, None, :])  # (J,4,3): f(e_i) = S_ii
    both = tf.quaternion_apply(pair_sum[None], v[:, None, :]).reshape(-1, 4, 4, 3)  # f(e_i + e_k)
    cross = 0.5 * (both - single[:, :, None, :] - single[:, None, :, :])  # S_ik for i != k
    sym = torch.where(torch.eye(4, dtype=torch.bool)[None, :, :, None], single[:, :, None, :], cross)
    return sym.reshape(-1, 16, 3).transpose(1, 2)
