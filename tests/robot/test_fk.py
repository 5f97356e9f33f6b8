"""G1Kinematics against MuJoCo's own forward kinematics on random configurations."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from ikmr_cli import paths
from ikmr_cli.robot import fk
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
    root_pos: np.ndarray, root_quat: np.ndarray, dof_pos: np.ndarray, xml: Path | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """xpos, xquat of every body but the world, per configuration."""
    model = load_mj_model(xml, scene=False)
    data = mujoco.MjData(model)
    out_pos, out_quat = [], []
    for p, q, d in zip(root_pos, root_quat, dof_pos, strict=True):
        data.qpos[:] = np.concatenate([p, q, d])
        mujoco.mj_kinematics(model, data)
        out_pos.append(data.xpos[1:].copy())
        out_quat.append(data.xquat[1:].copy())
    return np.array(out_pos), np.array(out_quat)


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
    ref_pos, ref_quat = _mujoco_poses(root_pos, root_quat, dof_pos)
    assert np.abs(pos.numpy() - ref_pos).max() < tol
    assert _quat_error(quat.numpy(), ref_quat) < tol
    assert kin.body_names == tuple(load_mj_model(scene=False).body(b).name for b in range(1, 31))


@pytest.mark.parametrize(("dtype", "tol"), [(torch.float64, 1e-9), (torch.float32, 1e-5)])
def test_numpy_poses_match_mujoco_and_the_torch_chain(dtype: torch.dtype, tol: float) -> None:
    kin = G1Kinematics(dtype=dtype)
    root_pos, root_quat, dof_pos = _random_configs(64, seed=2, kin=kin)
    pos, quat = kin.poses(root_pos, 1.3 * root_quat, dof_pos)  # the root quaternion need not be unit
    assert pos.dtype == torch.empty((), dtype=dtype).numpy().dtype and pos.shape == (64, 30, 3)
    ref_pos, ref_quat = _mujoco_poses(root_pos, root_quat, dof_pos)
    assert np.abs(pos - ref_pos).max() < tol and _quat_error(quat, ref_quat) < tol
    torch_pos, _ = kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos))
    assert np.abs(pos - torch_pos.numpy()).max() < tol
    lead_pos, _ = kin.poses(root_pos.reshape(8, 8, 3), 1.3 * root_quat.reshape(8, 8, 4), dof_pos.reshape(8, 8, -1))
    np.testing.assert_array_equal(lead_pos.reshape(64, 30, 3), pos)


def test_unnormalised_root_quaternion_and_batch_shapes() -> None:
    kin = G1Kinematics(dtype=torch.float64)
    root_pos, root_quat, dof_pos = _random_configs(6, seed=2, kin=kin)
    ref_pos, _ = _mujoco_poses(root_pos, root_quat, dof_pos)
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
    empty_pos, empty_quat = kin.forward(
        kin.tensor(np.zeros((0, 3))), kin.tensor(np.zeros((0, 4))), kin.tensor(np.zeros((0, 29)))
    )
    assert empty_pos.shape == (0, 30, 3) and empty_quat.shape == (0, 30, 4)
    with pytest.raises(ValueError, match=r"dof_pos \(...,29\)"):
        kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos[:, :28]))


def test_gradients_match_finite_differences() -> None:
    """The decoder's FK loss backpropagates through forward() (checked on a random linear loss)."""
    kin = G1Kinematics(dtype=torch.float64)
    root_pos, root_quat, dof_pos = (torch.from_numpy(a) for a in _random_configs(2, seed=4, kin=kin))
    gen = torch.Generator().manual_seed(0)
    w_pos = torch.randn(2, 30, 3, generator=gen, dtype=torch.float64)
    w_quat = torch.randn(2, 30, 4, generator=gen, dtype=torch.float64)

    def loss(quat: torch.Tensor, dof: torch.Tensor) -> torch.Tensor:
        pos, body_quat = kin.forward(root_pos, quat, dof)
        return (pos * w_pos).sum() + (body_quat * w_quat).sum()

    inputs = (root_quat.clone().requires_grad_(True), dof_pos.clone().requires_grad_(True))
    assert torch.autograd.gradcheck(loss, inputs, eps=1e-6, atol=1e-5, fast_mode=True)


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


def test_fixed_bodies_of_another_mjcf(tmp_path: Path) -> None:
    """Official G1 MJCFs may hang joint-less links (head, sensors) on the chain."""
    text = paths.G1_XML.read_text().replace(
        '<body name="left_shoulder_pitch_link"',
        '<body name="head_link" pos="0.01 0.02 0.4" quat="0.9 0.1 0.3 0.2"><inertial pos="0 0 0" mass="0.1" '
        'diaginertia="1e-4 1e-4 1e-4" /><body name="camera_link" pos="0.05 0 0.03" quat="0.7 0 0.7 0">'
        '<inertial pos="0 0 0" mass="0.01" diaginertia="1e-5 1e-5 1e-5" /></body></body>'
        '<body name="left_shoulder_pitch_link"',
    )
    other = tmp_path / "g1_with_head.xml"
    other.write_text(text)
    kin = G1Kinematics(other, dtype=torch.float64)
    assert {"head_link", "camera_link"} <= set(kin.body_names) and len(kin.body_names) == 32
    root_pos, root_quat, dof_pos = _random_configs(16, seed=6, kin=kin)
    ref_pos, ref_quat = _mujoco_poses(root_pos, root_quat, dof_pos, other)
    pos, quat = kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos))
    assert np.abs(pos.numpy() - ref_pos).max() < 1e-9
    assert _quat_error(quat.numpy(), ref_quat) < 1e-9


@pytest.mark.parametrize("frames", [2, 17, 300])
def test_compiled_poses_are_the_numpy_chain_to_the_bit(frames: int) -> None:
    """``poses`` (compiled, frame by frame) gives what the level-by-level chain on numpy arrays gives
    (numpy's matrix products) to the last bit, in the converter's float32, for any clip length."""
    kin = G1Kinematics()
    rng = np.random.default_rng(frames)
    root_pos, root_quat = rng.normal(size=(frames, 3)), rng.normal(size=(frames, 4))
    dof = rng.uniform(-2, 2, size=(frames, 29))
    c = kin._np
    half = 0.5 * np.pad(dof.astype(np.float32), ((0, 0), (0, 1))).T[c["dof"]]
    q = root_quat.astype(np.float32).T
    levels = [(m.numpy(), r.numpy()) for m, r in kin._levels]
    poss, quats = fk._chain(root_pos.astype(np.float32).T[None], (q / np.sqrt((q * q).sum(axis=0)))[None],
                            np.cos(half), np.sin(half), levels, c["compose"], c["rotate"])
    order = kin._order.numpy()
    pos, quat = kin.poses(root_pos, root_quat, dof)
    assert np.ascontiguousarray(np.concatenate(poss)[order].transpose(2, 0, 1)).tobytes() == pos.tobytes()
    assert np.ascontiguousarray(np.concatenate(quats)[order].transpose(2, 0, 1)).tobytes() == quat.tobytes()
