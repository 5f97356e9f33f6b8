"""AMASS-layout motions (.npz): SMPL-H, SMPL-X stage-ii and plain SMPL, into :class:`HumanMotion`.

Only the 22 body joints are read (hands, jaw and eyes are ignored). AMASS is z-up: the root
orientation maps SMPL's y-up body into the world, and SMPL places the pelvis at ``trans + J_0``
(the pelvis rest position, added unrotated). Files load with ``allow_pickle=False``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from numba import njit

from ikmr_cli.files import NpzArrays, open_npz
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, HumanMotion
from ikmr_cli.human.resample import exact_frames
from ikmr_cli.human.skeleton import BodyModelError, normalize_gender, rest_offsets
from ikmr_cli.io.read_errors import MotionReadError, NotAMotion, is_shape_file
from ikmr_cli.jit import JIT, fma_norm

MAX_FPS = 1000.0
FPS_KEYS = ("mocap_framerate", "mocap_frame_rate", "fps")
POSE_LAYOUTS = {156: "amass-smplh", 165: "amass-smplx", 72: "smpl"}  # poses width -> format
_BODY = 3 * NUM_JOINTS  # root + 21 body joints, axis-angle


def _numeric(path: Path, npz: NpzArrays, key: str, shape: tuple[int | None, ...] | None) -> np.ndarray:
    """A finite float64 array of ``shape`` (a None entry: any size; None: any shape) stored under ``key``."""
    return _finite(path, key, _array(path, npz, key, shape))


def _array(path: Path, npz: NpzArrays, key: str, shape: tuple[int | None, ...] | None,
           mapped: bool = False) -> np.ndarray:
    """The numeric array of ``shape`` (as in ``_numeric``) stored under ``key``, as stored (``mapped``:
    mapped from the file, read where sliced: ``NpzArrays.mapped``)."""
    arr = npz.mapped(key) if mapped else npz[key]
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise MotionReadError(f"{path}: '{key}' must be numeric, got dtype {arr.dtype}")
    if shape is not None and (arr.ndim != len(shape) or
                              any(s is not None and s != n for s, n in zip(shape, arr.shape, strict=True))):
        want = "(" + ", ".join("T" if s is None else str(s) for s in shape) + ")"
        raise MotionReadError(f"{path}: '{key}' has shape {arr.shape}, expected {want}")
    return arr


def _finite(path: Path, key: str, arr: np.ndarray) -> np.ndarray:
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        raise MotionReadError(f"{path}: '{key}' holds NaN/Inf values")
    return arr


def _body_pose(path: Path, npz: NpzArrays) -> tuple[list[tuple[str, np.ndarray, int]], str]:
    """The stored arrays of the 22 body joints' axis-angle as (key, array mapped from the file, columns
    used), and the format name; ``_read_pose`` reads them."""
    if "pose_body" in npz.files or "root_orient" in npz.files:
        body = _array(path, npz, "pose_body", (None, _BODY - 3), mapped=True)
        root = _array(path, npz, "root_orient", (body.shape[0], 3), mapped=True)
        return [("root_orient", root, 3), ("pose_body", body, _BODY - 3)], "amass-smplx"
    if "poses" not in npz.files:
        raise MotionReadError(f"{path}: missing key 'poses' (or 'pose_body' + 'root_orient')")
    poses = _array(path, npz, "poses", (None, None), mapped=True)
    if poses.shape[1] not in POSE_LAYOUTS:
        raise MotionReadError(f"{path}: 'poses' has shape {poses.shape}, expected (T, 156) SMPL-H, "
                              "(T, 165) SMPL-X or (T, 72) SMPL")
    return [("poses", poses, _BODY)], POSE_LAYOUTS[poses.shape[1]]


def _read_pose(path: Path, parts: list[tuple[str, np.ndarray, int]], frames: np.ndarray | slice) -> np.ndarray:
    """Axis-angle (T, 66) of the body joints at ``frames``, from ``_body_pose``'s arrays: only these
    frames and the body joints' columns are read and checked (hands, jaw and eyes may hold anything), and
    copied once (by the concatenation)."""
    return np.concatenate([_finite(path, key, arr[frames, :cols]) for key, arr, cols in parts], axis=1)


def _fps(path: Path, npz: NpzArrays) -> float:
    key = next((k for k in FPS_KEYS if k in npz.files), None)
    if key is None:
        raise MotionReadError(f"{path}: missing key 'mocap_framerate' (or {', '.join(FPS_KEYS[1:])})")
    fps = _numeric(path, npz, key, None)
    if fps.size != 1:
        raise MotionReadError(f"{path}: '{key}' must be one number, got shape {fps.shape}")
    fps = float(fps.item())
    if not 0.0 < fps <= MAX_FPS:
        raise MotionReadError(f"{path}: frame rate {fps:g} fps is not in (0, {MAX_FPS:g}]")
    return fps


def _betas(path: Path, npz: NpzArrays) -> np.ndarray:
    """Shape coefficients (N,), also accepted as (1, N); zeros (the mean shape) when absent."""
    if "betas" not in npz.files:
        return np.zeros(16)
    betas = _numeric(path, npz, "betas", None)
    if betas.ndim not in (1, 2) or betas.ndim == 2 and betas.shape[0] != 1:
        raise MotionReadError(f"{path}: 'betas' has shape {betas.shape}, expected (N,) or (1, N)")
    return betas.reshape(-1)


def _gender(path: Path, npz: NpzArrays) -> str:
    if "gender" not in npz.files:
        return "neutral"
    raw = npz["gender"]
    try:
        return normalize_gender(raw)
    except ValueError as err:
        raise MotionReadError(f"{path}: {err}") from err


def read_amass(path: str | Path, *, body_model: str | Path | None = None, fps: float | None = None) -> HumanMotion:
    """Read an AMASS-layout .npz into a :class:`HumanMotion` (skeleton from betas, see human.skeleton).

    ``fps``: when every frame at this rate is a captured frame (120 -> 30 fps), only those frames are
    read into rotations (the clip comes at ``fps``); otherwise the clip keeps its own rate."""
    path = Path(path)
    if is_shape_file(path):
        raise NotAMotion(f"{path}: an AMASS body-shape file, not a motion (skipped)")
    with open_npz(path, MotionReadError) as npz:
        parts, fmt = _body_pose(path, npz)
        frames = parts[0][1].shape[0]
        if frames < 2:
            raise MotionReadError(f"{path}: {frames} frame(s); a motion needs at least 2")
        trans = _numeric(path, npz, "trans", (frames, 3))
        source_fps, betas, gender = _fps(path, npz), _betas(path, npz), _gender(path, npz)
        picked = exact_frames(frames, source_fps, fps) if fps is not None else None
        pose = _read_pose(path, parts, slice(None) if picked is None else picked)
        del parts  # the file's maps
    try:
        offsets = rest_offsets(gender, betas, body_model)
    except BodyModelError:
        raise
    except ValueError as err:
        raise MotionReadError(f"{path}: {err}") from err
    if picked is not None:
        trans, source_fps = trans[picked], float(fps)
    quats = axis_angle_quaternions(pose.reshape(-1, NUM_JOINTS, 3))
    return HumanMotion(fps=source_fps, root_pos=trans + offsets[0], quats=quats, offsets=offsets, source=str(path),
                       format=fmt, gender=gender, betas=betas, joints_present=SMPL_JOINTS)


def axis_angle_quaternions(axis_angle: np.ndarray) -> np.ndarray:
    """wxyz quaternions (..., 4) float64 of axis-angle vectors (..., 3): what
    ``pytorch_kinematics.transforms.axis_angle_to_quaternion`` gives, bit for bit, with its norms,
    products and selection compiled (numba; torch's norm fuses its multiply-adds, so these do too) and
    its sines and cosines still torch's, on one contiguous row as there (torch's per-op overhead and the
    concatenation were most of a clip's conversion)."""
    vec = np.ascontiguousarray(axis_angle, dtype=np.float64).reshape(-1, 3)
    angle = _norms(vec)
    half = 0.5 * angle
    with torch.no_grad():
        sin, cos = (f(torch.from_numpy(half)).numpy() for f in (torch.sin, torch.cos))
    return _assemble(vec, angle, sin, cos).reshape(*np.shape(axis_angle)[:-1], 4)


@njit(**JIT)
def _norms(vec: np.ndarray) -> np.ndarray:
    """Lengths (N,) of vectors (N, 3): ``torch.linalg.vector_norm``'s sqrt(fma(z, z, fma(y, y, x x)))."""
    out = np.empty(vec.shape[0])
    for i in range(vec.shape[0]):
        out[i] = fma_norm(vec[i, 0], vec[i, 1], vec[i, 2])
    return out


@njit(**JIT)
def _assemble(vec: np.ndarray, angle: np.ndarray, sin: np.ndarray, cos: np.ndarray) -> np.ndarray:
    """(cos, vec sin / angle) (N, 4) from the half angles' sines and cosines; under an angle of 1e-6 the
    series 1/2 - angle^2 / 48 stands for sin(angle / 2) / angle."""
    out = np.empty((vec.shape[0], 4))
    for i in range(vec.shape[0]):
        a = angle[i]
        s = 0.5 - (a * a) / 48 if abs(a) < 1e-6 else sin[i] / a
        out[i, 0] = cos[i]
        for k in range(3):
            out[i, k + 1] = vec[i, k] * s
    return out
