"""The native trajectory NPZ: what ``convert`` writes by default and ``validate`` reads (DESIGN.md).

Arrays: ``fps`` (float64), ``joint_names`` (29,), ``dof_pos``/``dof_vel`` (T,29), ``root_pos``,
``root_quat`` (wxyz), ``root_lin_vel``, ``root_ang_vel`` (world), ``body_names`` (B,), ``body_pos_w``,
``body_quat_w`` (wxyz), ``body_lin_vel_w``, ``body_ang_vel_w`` (float32), ``contacts`` (T,2) bool (left,
right foot stance of the source; written when known, optional on reading); provenance ``source``,
``ikmr_version``, ``checkpoint_sha256`` (and any further string entries) as 0-d unicode arrays. No
object arrays: the file loads with ``allow_pickle=False``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ikmr_cli.errors import InputError
from ikmr_cli.files import open_npz, save_npz
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import DOF_ORDER, NUM_DOF, G1Spec
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import trajectory_arrays

PROVENANCE_KEYS = ("source", "ikmr_version", "checkpoint_sha256")

# Trajectory arrays and their trailing shapes ("T" frames, "B" bodies); the optional ones may be absent.
_ARRAYS: dict[str, tuple[str | int, ...]] = {
    "dof_pos": ("T", NUM_DOF),
    "dof_vel": ("T", NUM_DOF),
    "root_pos": ("T", 3),
    "root_quat": ("T", 4),
    "root_lin_vel": ("T", 3),
    "root_ang_vel": ("T", 3),
    "body_pos_w": ("T", "B", 3),
    "body_quat_w": ("T", "B", 4),
}
_OPTIONAL_ARRAYS: dict[str, tuple[str | int, ...]] = {
    "body_lin_vel_w": ("T", "B", 3),
    "body_ang_vel_w": ("T", "B", 3),
}
_NAMES = ("joint_names", "body_names")
_CONTACTS = "contacts"


class TrajectoryReadError(InputError):
    """A native trajectory file that cannot be used; the message names the file and the reason."""


def write_native(
    path: str | Path,
    motion: RobotMotion,
    *,
    provenance: dict[str, str],
    kin: G1Kinematics | None = None,
    spec: G1Spec | None = None,
    arrays: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write ``motion`` with its velocities and body poses to ``path`` atomically; returns the path.

    ``arrays``: the clip's ``trajectory_arrays`` when the caller already has them (the converter
    computes them once per clip for every format); otherwise they are computed here.
    """
    path = Path(path)
    missing = [k for k in PROVENANCE_KEYS if k not in provenance]
    if missing:
        raise ValueError(f"{path}: provenance lacks {', '.join(missing)}")
    if arrays is None:
        kin = kin if kin is not None else G1Kinematics(spec.xml if spec is not None else None)
        arrays = trajectory_arrays(motion, kin, spec)
    arrays = dict(arrays)
    clash = sorted(set(provenance) & set(arrays))
    if clash:
        raise ValueError(f"{path}: provenance keys {', '.join(clash)} clash with trajectory arrays")
    arrays.update({k: np.array(str(v), dtype=np.str_) for k, v in provenance.items()})
    save_npz(path, arrays)
    return path


def read_native(path: str | Path) -> tuple[RobotMotion, dict[str, str]]:
    """Load and validate a native trajectory; returns the motion and its provenance strings."""
    path = Path(path)
    with open_npz(path, TrajectoryReadError) as npz:
        data = npz.all()
    missing = [k for k in ("fps", *_NAMES, *_ARRAYS, *PROVENANCE_KEYS) if k not in data]
    if missing:
        raise TrajectoryReadError(f"{path}: missing key(s) {', '.join(missing)}")
    fps = data["fps"]
    if fps.shape != () or fps.dtype.kind not in "fiu" or not np.isfinite(fps) or fps <= 0:
        raise TrajectoryReadError(f"{path}: fps must be one positive number, got {fps!r}")
    for key in _NAMES:
        if data[key].ndim != 1 or data[key].dtype.kind != "U":
            raise TrajectoryReadError(f"{path}: {key} must be a 1-D unicode array, got {data[key].dtype}")
    if tuple(data["joint_names"]) != DOF_ORDER:
        raise TrajectoryReadError(f"{path}: joint_names differ from the G1 dof_order")
    dims = {"T": data["dof_pos"].shape[0] if data["dof_pos"].ndim else 0, "B": len(data["body_names"])}
    if dims["T"] < 1:
        raise TrajectoryReadError(f"{path}: no frames")
    for key, shape in {**_ARRAYS, **{k: v for k, v in _OPTIONAL_ARRAYS.items() if k in data}}.items():
        _check_array(path, key, data[key], tuple(dims.get(d, d) for d in shape))
    contacts = data.get(_CONTACTS)
    if contacts is not None and (contacts.dtype != np.bool_ or contacts.shape != (dims["T"], 2)):
        raise TrajectoryReadError(f"{path}: contacts must be a (T, 2) bool array, got {contacts.dtype} {contacts.shape}")
    norm = np.linalg.norm(data["root_quat"], axis=-1)
    if np.abs(norm - 1.0).max() > 1e-3:
        raise TrajectoryReadError(
            f"{path}: root_quat is not unit length (norm {norm.min():.4g}..{norm.max():.4g})"
        )
    provenance = {}
    for key, value in data.items():
        if key in _NAMES or key in _ARRAYS or key in _OPTIONAL_ARRAYS or key in ("fps", _CONTACTS):
            continue
        if value.shape != () or value.dtype.kind != "U":
            raise TrajectoryReadError(f"{path}: provenance entry {key} must be a string")
        provenance[key] = str(value)
    motion = RobotMotion(
        fps=float(fps),
        root_pos=data["root_pos"].astype(np.float64),
        root_quat=data["root_quat"].astype(np.float64),
        dof_pos=data["dof_pos"].astype(np.float64),
        source=provenance["source"],
        contacts=contacts,
    )
    return motion, provenance


def _check_array(path: Path, key: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.dtype.kind != "f":
        raise TrajectoryReadError(f"{path}: {key} has dtype {arr.dtype}, expected floating point")
    if arr.shape != shape:
        raise TrajectoryReadError(f"{path}: {key} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise TrajectoryReadError(f"{path}: {key} holds NaN or Inf")
