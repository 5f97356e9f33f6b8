"""Writers for the trajectory formats that downstream trainers read.

Each writer takes the native trajectory arrays (``robot.post.trajectory_arrays``: DESIGN.md keys, wxyz,
MJCF joint and body order) at the rate that format wants and writes atomically (temp name + rename).

- **BeyondMimic / mjlab NPZ** (``mjlab.scripts.csv_to_npz``): ``fps`` (1,), ``joint_pos`` (T,29),
  ``joint_vel`` (T,29), ``body_pos_w`` (T,30,3), ``body_quat_w`` (T,30,4) wxyz, ``body_lin_vel_w``,
  ``body_ang_vel_w`` (T,30,3), float32, 50 fps by default. mjlab's G1 entity keeps the MJCF order for
  joints and bodies (world body excluded), which is this project's order (the G1 MJCF here is mjlab's),
  so no reordering is needed. The original Isaac Lab BeyondMimic orders joints breadth-first instead:
  retarget such files with that tool's own csv_to_npz from the CSV export.
- **Unitree LAFAN1-style CSV**: 30 fps, no header, one row a frame: root xyz, root quaternion xyzw,
  the 29 joints in MJCF order.
- **GMR pickle**: ``fps``, ``root_pos`` (T,3), ``root_rot`` (T,4) xyzw, ``dof_pos`` (T,29),
  ``local_body_pos`` (T,B,3) body positions in the root frame, ``link_body_list`` (B body names).
- **holosoma NPZ** (``holosoma_retargeting.data_conversion.convert_data_format_mj``): MuJoCo state as
  ``joint_pos`` = qpos (T,7+29: root xyz, quat wxyz, joints), ``joint_vel`` = root linear and angular
  velocity (world) then joint velocities (T,6+29), body arrays over every MuJoCo body including
  ``world`` (T,31,...), body velocities at the body's centre of mass (``mj_objectVelocity`` on
  mjOBJ_BODY), ``joint_names`` (29,), ``body_names`` (31,), ``fps`` (1,).
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ikmr_cli.files import atomic, save_npz
from ikmr_cli.robot.g1 import mass_properties
from ikmr_cli.robot.motion import RobotMotion

CSV_FPS = 30.0
BEYONDMIMIC_FPS = 50.0


def resample_robot(motion: RobotMotion, fps: float) -> RobotMotion:
    """The same trajectory at ``fps``: linear for positions and joints, slerp for the root rotation,
    the nearest frame's foot contacts."""
    n = motion.num_frames
    if n < 2 or abs(fps - motion.fps) < 1e-9:
        return RobotMotion(fps, motion.root_pos, motion.root_quat, motion.dof_pos, motion.source, motion.contacts)
    times = np.arange(n) / motion.fps
    t_out = np.minimum(np.arange(0.0, times[-1] + 1e-9, 1.0 / fps), times[-1])
    u = t_out * motion.fps
    i0 = np.minimum(np.floor(u).astype(int), n - 2)
    a = (u - i0)[:, None]

    def lerp(x: np.ndarray) -> np.ndarray:
        return x[i0] * (1.0 - a) + x[i0 + 1] * a

    rot = Slerp(times, Rotation.from_quat(motion.root_quat, scalar_first=True))(t_out)
    contacts = None if motion.contacts is None else motion.contacts[np.rint(u).astype(int)]
    return RobotMotion(fps, lerp(motion.root_pos), rot.as_quat(scalar_first=True), lerp(motion.dof_pos),
                       motion.source, contacts)


def _fps_array(arrays: dict) -> np.ndarray:
    fps = float(arrays["fps"])
    return np.array([round(fps)]) if abs(fps - round(fps)) < 1e-9 else np.array([fps])


def _f32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def write_beyondmimic(path: Path, arrays: dict) -> None:
    """BeyondMimic / mjlab motion NPZ (keys and shapes of mjlab's csv_to_npz)."""
    save_npz(Path(path), {
        "fps": _fps_array(arrays),
        "joint_pos": _f32(arrays["dof_pos"]),
        "joint_vel": _f32(arrays["dof_vel"]),
        "body_pos_w": _f32(arrays["body_pos_w"]),
        "body_quat_w": _f32(arrays["body_quat_w"]),
        "body_lin_vel_w": _f32(arrays["body_lin_vel_w"]),
        "body_ang_vel_w": _f32(arrays["body_ang_vel_w"]),
    })


def write_csv(path: Path, arrays: dict) -> None:
    """Unitree LAFAN1-style CSV: no header, root xyz, quaternion xyzw, 29 joints per row."""
    quat_xyzw = np.asarray(arrays["root_quat"])[:, [1, 2, 3, 0]]
    rows = np.concatenate([arrays["root_pos"], quat_xyzw, arrays["dof_pos"]], axis=1)
    with atomic(Path(path)) as tmp:
        np.savetxt(tmp, rows, fmt="%.6f", delimiter=",")


def write_gmr(path: Path, arrays: dict) -> None:
    """GMR motion pickle (root_rot xyzw; local_body_pos in the root frame)."""
    root_pos = np.asarray(arrays["root_pos"], dtype=np.float64)
    root_rot = Rotation.from_quat(arrays["root_quat"], scalar_first=True)
    rel = np.asarray(arrays["body_pos_w"], dtype=np.float64) - root_pos[:, None, :]
    local = np.einsum("tji,tbj->tbi", root_rot.as_matrix(), rel)  # R^T (p - root)
    fps = float(arrays["fps"])
    data = {
        "fps": round(fps) if abs(fps - round(fps)) < 1e-9 else fps,
        "root_pos": root_pos,
        "root_rot": root_rot.as_quat(),
        "dof_pos": np.asarray(arrays["dof_pos"], dtype=np.float64),
        "local_body_pos": _f32(local),
        "link_body_list": [str(b) for b in arrays["body_names"]],
    }
    with atomic(Path(path)) as tmp, open(tmp, "wb") as fh:
        pickle.dump(data, fh, protocol=pickle.HIGHEST_PROTOCOL)


def write_holosoma(path: Path, arrays: dict) -> None:
    """holosoma NPZ: MuJoCo qpos/qvel layout and every MuJoCo body, world included."""
    t = np.asarray(arrays["dof_pos"]).shape[0]
    quat = np.asarray(arrays["body_quat_w"])
    ang = np.asarray(arrays["body_ang_vel_w"])
    com_w = Rotation.from_quat(quat.reshape(-1, 4), scalar_first=True).apply(
        np.broadcast_to(mass_properties()[1], quat.shape[:2] + (3,)).reshape(-1, 3)).reshape(quat.shape[:2] + (3,))
    com_vel = np.asarray(arrays["body_lin_vel_w"]) + np.cross(ang, com_w)

    def with_world(x: np.ndarray, world: list[float]) -> np.ndarray:
        return np.concatenate([np.broadcast_to(np.array(world), (t, 1, len(world))), x], axis=1)

    save_npz(Path(path), {
        "fps": _fps_array(arrays),
        "joint_pos": np.concatenate([arrays["root_pos"], arrays["root_quat"], arrays["dof_pos"]], axis=1),
        "joint_vel": np.concatenate([arrays["root_lin_vel"], arrays["root_ang_vel"], arrays["dof_vel"]], axis=1),
        "body_pos_w": with_world(np.asarray(arrays["body_pos_w"]), [0.0, 0.0, 0.0]),
        "body_quat_w": with_world(quat, [1.0, 0.0, 0.0, 0.0]),
        "body_lin_vel_w": with_world(com_vel, [0.0, 0.0, 0.0]),
        "body_ang_vel_w": with_world(ang, [0.0, 0.0, 0.0]),
        "joint_names": np.asarray(arrays["joint_names"], dtype=str),
        "body_names": np.asarray(["world", *[str(b) for b in arrays["body_names"]]]),
    })
