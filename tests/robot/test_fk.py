"""G1Kinematics against MuJoCo's own forward kinematics on random configurations."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import load_mj_model


def _random_configs(n: int, seed: int, kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    root_pos = rng.normal(scale=2.0, size=(n, 3))
    root_quat = rng.normal(size=(n, 4))
    root_quat /= np.linalg.norm(root_quat, axis=1, keepdims=True)
    dof_pos = rng.uniform(kin.spec.lower, kin.spec.upper, size=(n, 29))
    return root_pos, root_quat, dof_pos


def _mujoco_poses(
    root_pos: np.ndarray, root_quat: np.ndarray, dof_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xpos, xquat of every body but the world, and site_xpos, per configuration."""
    model = load_mj_model(scene=False)
    data = mujoco.MjData(model)
    out_pos, out_quat, out_site = [], [], []
    for p, q, d in zip(root_pos, root_quat, dof_pos, strict=True):
        data.qpos[:] = np.concatenate([p, q, d])
        mujoco.mj_kinematics(model, data)
        out_pos.append(data.xpos[1:].copy())
        out_quat.append(data.xquat[1:].copy())
        out_site.append(data.site_xpos.copy())
    return np.array(out_pos), np.array(out_quat), np.array(out_site)


def _quat_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest component error up to the quaternion sign."""
    sign = np.sign(np.sum(a * b, axis=-1, keepdims=True))
    return float(np.abs(a - sign * b).max())


@pytest.mark.parametrize(("dtype", "tol"), [(torch.float64, 1e-9), (torch.float32, 1e-5)])
def test_matches_mujoco_on_random_configurations(dtype: torch.dtype, tol: float) -> None:
    """float64 agrees to ~1e-15 m, float32 to ~1e-6 m (measured max 6e-7 m over these configs)."""
    kin = G1Kinematics(dtype=dtype)
    root_pos, root_quat, dof_pos = _random_configs(64, seed=1, kin=kin)
    pos, quat = kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos))
    assert pos.dtype == dtype and pos.shape == (64, 30, 3) and quat.shape == (64, 30, 4)
    ref_pos, ref_quat, _ = _mujoco_poses(root_pos, root_quat, dof_pos)
    assert np.abs(pos.numpy() - ref_pos).max() < tol
    assert _quat_error(quat.numpy(), ref_quat) < tol
    assert kin.body_names == tuple(load_mj_model(scene=False).body(b).name for b in range(1, 31))


def test_unnormalised_root_quaternion_and_batch_shapes() -> None:
    kin = G1Kinematics(dtype=torch.float64)
    root_pos, root_quat, dof_pos = _random_configs(6, seed=2, kin=kin)
    ref_pos, _, _ = _mujoco_poses(root_pos, root_quat, dof_pos)
    pos, quat = kin.forward(
        kin.tensor(root_pos).reshape(2, 3, 3),
        3.0 * kin.tensor(root_quat).reshape(2, 3, 4),
        kin.tensor(dof_pos).reshape(2, 3, 29),
    )
    assert pos.shape == (2, 3, 30, 3) and quat.shape == (2, 3, 30, 4)
    np.testing.assert_allclose(pos.reshape(6, 30, 3).numpy(), ref_pos, atol=1e-9)
    one_pos, _ = kin.forward(kin.tensor(root_pos[0]), kin.tensor(root_quat[0]), kin.tensor(dof_pos[0]))
    assert one_pos.shape == (30, 3)
    np.testing.assert_allclose(one_pos.numpy(), ref_pos[0], atol=1e-9)


def test_points_give_mujoco_site_positions() -> None:
    kin = G1Kinematics(dtype=torch.float64)
    root_pos, root_quat, dof_pos = _random_configs(16, seed=3, kin=kin)
    _, _, ref_site = _mujoco_poses(root_pos, root_quat, dof_pos)
    model = load_mj_model(scene=False)
    names = [model.site(s).name for s in range(model.nsite)]
    pos, quat = kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos))
    sites = [kin.spec.sites[n] for n in names]
    world = kin.points(
        pos, quat, [kin.body_index(s.body) for s in sites], kin.tensor(np.array([s.pos for s in sites]))
    )
    np.testing.assert_allclose(world.numpy(), ref_site, atol=1e-9)


def test_gradients_match_finite_differences() -> None:
    """The decoder's FK loss backpropagates through forward()."""
    kin = G1Kinematics(dtype=torch.float64)
    root_pos, root_quat, dof_pos = (torch.from_numpy(a) for a in _random_configs(1, seed=4, kin=kin))
    dof = dof_pos.clone().requires_grad_(True)
    quat = root_quat.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda q, d: kin.forward(root_pos, q, d), (quat, dof), eps=1e-6, atol=1e-5
    )


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu() -> None:
    cpu = G1Kinematics(dtype=torch.float64)
    gpu = G1Kinematics(device="cuda", dtype=torch.float64)
    arrays = _random_configs(32, seed=5, kin=cpu)
    pos_c, quat_c = cpu.forward(*(cpu.tensor(a) for a in arrays))
    pos_g, quat_g = gpu.forward(*(gpu.tensor(a) for a in arrays))
    assert pos_g.device.type == "cuda"
    np.testing.assert_allclose(pos_g.cpu().numpy(), pos_c.numpy(), atol=1e-9)
    np.testing.assert_allclose(quat_g.cpu().numpy(), quat_c.numpy(), atol=1e-9)
