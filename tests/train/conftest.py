"""A tiny paired set in the `ikmr pairs` layout: smooth random human motions and G1 targets that are a
fixed function of them (so a network can learn the mapping), roots consistent with the teacher's scaling."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import SMPL_REST_TO_WORLD
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.model.features import MODEL_FPS, root_scale
from ikmr_cli.robot.g1 import load_spec


def smooth(rng: np.random.Generator, frames: int, dims: int, knots: int = 6) -> np.ndarray:
    """Smooth random curves (frames, dims) in [-1, 1] (interpolated random knots)."""
    t = np.linspace(0, 1, knots)
    vals = rng.uniform(-1, 1, (knots, dims))
    tt = np.linspace(0, 1, frames)
    return np.stack([np.interp(tt, t, vals[:, d]) for d in range(dims)], axis=1)


def make_pair(rng: np.random.Generator, frames: int) -> dict[str, np.ndarray]:
    spec = load_spec()
    offsets = rest_offsets("neutral")
    c = smooth(rng, frames, 8)
    mix = np.random.default_rng(7).normal(size=(8, 21 * 3)) * 0.15
    aa = np.zeros((frames, 22, 3))
    aa[:, 1:] = (c @ mix).reshape(frames, 21, 3)
    yaw = np.cumsum(c[:, 0]) * 0.02
    speed = 0.8 + 0.3 * c[:, 1]
    root = np.zeros((frames, 3))
    root[:, 0] = np.cumsum(speed * np.cos(yaw)) / MODEL_FPS
    root[:, 1] = np.cumsum(speed * np.sin(yaw)) / MODEL_FPS
    root[:, 2] = 0.93 + 0.03 * c[:, 2]
    global_rot = Rotation.from_euler("z", yaw[:, None]) * SMPL_REST_TO_WORLD
    quats = Rotation.from_rotvec(aa.reshape(-1, 3)).as_quat(scalar_first=True).reshape(frames, 22, 4)
    quats[:, 0] = global_rot.as_quat(scalar_first=True)
    dof_mix = np.random.default_rng(8).normal(size=(8, 29)) * 0.6
    u = np.tanh(c @ dof_mix)
    dof = spec.lower + 0.5 * (u + 1) * (spec.upper - spec.lower)
    robot_root = root * root_scale(offsets)
    return {
        "fps": np.float64(MODEL_FPS), "source": np.str_("synthetic test clip"),
        "human_quats": quats.astype(np.float32), "human_root_pos": root.astype(np.float32),
        "human_offsets": offsets.astype(np.float32), "robot_dof_pos": dof.astype(np.float32),
        "robot_root_pos": robot_root.astype(np.float32),
        "robot_root_quat": Rotation.from_euler("z", yaw[:, None]).as_quat(scalar_first=True).astype(np.float32),
    }


def write_pairs(out: Path, n: int, seed: int = 0) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    lines = []
    for i in range(n):
        frames = int(rng.integers(50, 140))
        np.savez(out / f"clip{i:02d}.npz", **make_pair(rng, frames))
        lines.append(json.dumps({"id": f"clip{i:02d}", "source": "test", "frames": frames, "fps": MODEL_FPS,
                                 "seconds": frames / MODEL_FPS, "kind": "synth"}))
    (out / "index.jsonl").write_text("\n".join(lines) + "\n")
    return out


@pytest.fixture(scope="session")
def tiny_pairs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_pairs(tmp_path_factory.mktemp("pairs"), 10)
