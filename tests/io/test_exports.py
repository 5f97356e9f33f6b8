"""Export formats: every writer's file read back with that consumer's keys, shapes and conventions."""

from __future__ import annotations

import pickle
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.io import exports
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model, mass_properties
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import trajectory_arrays


@pytest.fixture(scope="module")
def kin() -> G1Kinematics:
    return G1Kinematics()


def _motion(n: int = 45, fps: float = 30.0) -> RobotMotion:
    t = np.arange(n) / fps
    root = np.stack([0.5 * t, 0.1 * np.sin(t), 0.78 + 0.02 * np.cos(3 * t)], axis=1)
    quat = Rotation.from_euler("z", 0.8 * t[:, None]).as_quat(scalar_first=True)
    dof = 0.3 * np.sin(2 * t[:, None] + np.arange(29)[None, :] * 0.2)
    return RobotMotion(fps, root, quat, dof, "test")


@pytest.fixture(scope="module")
def arrays(kin: G1Kinematics) -> dict:
    return trajectory_arrays(_motion(), kin)


def test_resample_robot_keeps_the_path(kin: G1Kinematics) -> None:
    m = _motion()
    r = exports.resample_robot(m, 50.0)
    assert r.fps == 50.0 and r.num_frames == 1 + int((m.num_frames - 1) / 30.0 * 50.0 + 1e-9)
    np.testing.assert_allclose(r.root_pos[0], m.root_pos[0])
    np.testing.assert_allclose(r.root_pos[-1], m.root_pos[-1], atol=0.5 / 30)
    yaw = Rotation.from_quat(r.root_quat, scalar_first=True).as_euler("xyz")[:, 2]
    np.testing.assert_allclose(yaw, 0.8 * np.arange(r.num_frames) / 50.0, atol=1e-9)  # slerp of a constant turn


def _mujoco_bodies(m: RobotMotion) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """By MuJoCo, for a clip: every body's world position (T,B,3) and wxyz orientation (T,B,4)
    (``mj_kinematics``), its world angular velocity at the inner frames (T-2,B,3) from the central
    difference of qpos (``mj_differentiatePos``, ``mj_objectVelocity``), and the body names (world excluded)."""
    model = load_mj_model(scene=False)
    data = mujoco.MjData(model)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and model.jnt_qposadr[0] == 0
    qpos = np.zeros((m.num_frames, model.nq))
    qpos[:, :3], qpos[:, 3:7] = m.root_pos, m.root_quat
    for i, name in enumerate(DOF_ORDER):
        qpos[:, model.jnt_qposadr[model.joint(name).id]] = m.dof_pos[:, i]
    pos, quat, ang = [], [], []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos.append(data.xpos[1:].copy())
        quat.append(data.xquat[1:].copy())
    qvel, res = np.zeros(model.nv), np.zeros(6)
    for t in range(1, len(qpos) - 1):
        mujoco.mj_differentiatePos(model, qvel, 2.0 / m.fps, qpos[t - 1], qpos[t + 1])
        data.qpos[:], data.qvel[:] = qpos[t], qvel
        mujoco.mj_forward(model, data)
        frame = []
        for b in range(1, model.nbody):
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, b, res, 0)  # world frame: ang, lin
            frame.append(res[:3].copy())
        ang.append(frame)
    names = [model.body(b).name for b in range(1, model.nbody)]
    return np.array(pos), np.array(quat), np.array(ang), names


def test_beyondmimic_is_mjlabs_layout_of_mujocos_bodies(tmp_path: Path, kin: G1Kinematics) -> None:
    """mjlab's keys, shapes and dtypes; the body arrays against MuJoCo's own kinematics of the same qpos:
    positions and orientations (MJCF body order), linear velocities as differences of those positions
    (central inside, one-sided at the ends), angular velocities in the world frame, joint velocities as
    differences of the joints."""
    m50 = exports.resample_robot(_motion(), 50.0)
    a50 = trajectory_arrays(m50, kin)
    path = tmp_path / "m.npz"
    exports.write_beyondmimic(path, a50)
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    t, b = a50["dof_pos"].shape[0], len(kin.body_names)
    assert {k: v.shape for k, v in data.items()} == {
        "fps": (1,), "joint_pos": (t, 29), "joint_vel": (t, 29), "body_pos_w": (t, b, 3),
        "body_quat_w": (t, b, 4), "body_lin_vel_w": (t, b, 3), "body_ang_vel_w": (t, b, 3)}
    assert b == 30 and data["fps"][0] == 50
    assert all(v.dtype == np.float32 for k, v in data.items() if k != "fps")
    np.testing.assert_allclose(data["body_quat_w"][:, 0], a50["root_quat"], atol=1e-6)  # wxyz, pelvis first
    np.testing.assert_allclose(data["joint_pos"], a50["dof_pos"])
    dt = 1.0 / 50.0
    pos, quat, ang, names = _mujoco_bodies(m50)
    assert names == list(kin.body_names)
    np.testing.assert_allclose(data["body_pos_w"], pos, atol=1e-5)
    np.testing.assert_allclose(np.abs(np.sum(data["body_quat_w"] * quat, axis=-1)), 1.0, atol=1e-5)  # q ~ -q
    np.testing.assert_allclose(data["body_lin_vel_w"], np.gradient(pos, dt, axis=0), atol=1e-4)
    np.testing.assert_allclose(data["body_ang_vel_w"][1:-1], ang, atol=5e-3)
    np.testing.assert_allclose(data["joint_vel"], np.gradient(m50.dof_pos, dt, axis=0), atol=1e-4)
    assert np.abs(ang).max() > 0.5 and np.abs(data["body_lin_vel_w"]).max() > 0.3  # a motion that tells them apart


def test_csv_is_lafan1_layout(tmp_path: Path, arrays: dict) -> None:
    path = tmp_path / "m.csv"
    exports.write_csv(path, arrays)
    assert not path.read_text().splitlines()[0][0].isalpha()  # no header
    rows = np.loadtxt(path, delimiter=",")
    assert rows.shape == (arrays["dof_pos"].shape[0], 7 + 29)
    np.testing.assert_allclose(rows[:, :3], arrays["root_pos"], atol=1e-6)
    np.testing.assert_allclose(rows[:, 3:7], arrays["root_quat"][:, [1, 2, 3, 0]], atol=1e-6)  # xyzw
    np.testing.assert_allclose(rows[:, 7:], arrays["dof_pos"], atol=1e-6)


def test_gmr_pickle(tmp_path: Path, arrays: dict) -> None:
    path = tmp_path / "m.pkl"
    exports.write_gmr(path, arrays)
    with open(path, "rb") as fh:  # our own file, written just now
        data = pickle.load(fh)
    assert set(data) == {"fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"}
    assert data["fps"] == 30 and data["link_body_list"][0] == "pelvis"
    np.testing.assert_allclose(data["root_rot"], arrays["root_quat"][:, [1, 2, 3, 0]], atol=1e-6)
    np.testing.assert_allclose(data["local_body_pos"][:, 0], 0.0, atol=1e-6)  # the root in its own frame
    # local positions rotated and shifted back give the world positions
    rot = Rotation.from_quat(np.repeat(data["root_rot"], 30, axis=0))
    world = rot.apply(data["local_body_pos"].reshape(-1, 3)).reshape(-1, 30, 3) + data["root_pos"][:, None]
    np.testing.assert_allclose(world, arrays["body_pos_w"], atol=1e-5)


def test_holosoma_npz_is_mujoco_state(tmp_path: Path, arrays: dict) -> None:
    path = tmp_path / "m.npz"
    exports.write_holosoma(path, arrays)
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    t = arrays["dof_pos"].shape[0]
    assert data["joint_pos"].shape == (t, 36) and data["joint_vel"].shape == (t, 35)
    assert data["body_pos_w"].shape == (t, 31, 3) and data["body_names"][0] == "world"
    assert tuple(data["joint_names"]) == DOF_ORDER
    np.testing.assert_allclose(data["joint_pos"][:, 3:7], arrays["root_quat"], atol=1e-6)
    np.testing.assert_allclose(data["body_quat_w"][:, 0], [[1, 0, 0, 0]] * t)
    # body velocities are at the centres of mass: they match differences of the COM positions
    com = data["body_pos_w"][:, 1:] + Rotation.from_quat(data["body_quat_w"][:, 1:].reshape(-1, 4), scalar_first=True
                                                          ).apply(np.tile(mass_properties()[1], (t, 1))).reshape(t, 30, 3)
    fd = (com[2:] - com[:-2]) * 30.0 / 2
    np.testing.assert_allclose(data["body_lin_vel_w"][1:-1, 1:], fd, atol=0.02)


def test_atomic_write_leaves_the_old_file_or_the_new_one(tmp_path: Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("old")
    with pytest.raises(RuntimeError), exports.atomic(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert [p.name for p in tmp_path.iterdir()] == ["m.csv"] and path.read_text() == "old"
    with exports.atomic(path) as tmp:
        tmp.write_text("new")
    assert [p.name for p in tmp_path.iterdir()] == ["m.csv"] and path.read_text() == "new"
