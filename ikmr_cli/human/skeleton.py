"""The SMPL rest skeleton: joint offsets for a gender and betas, with or without a body-model file.

With the user's own SMPL-H / SMPL-X model .npz the joints are exact: ``J_regressor @ (v_template +
shapedirs @ betas)``. Without one, the mean skeleton of the gender (assets/smpl/skeleton.json) is
scaled uniformly by the stature that the betas imply, using the linear approximation of GMR
(general_motion_retargeting): ``stature = 1.66 m + 0.1 m * betas[0]`` (betas[1:] are ignored).
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ikmr_cli.errors import InputError
from ikmr_cli.files import NpzArrays, open_npz
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.paths import SMPL_SKELETON_JSON

GENDERS = ("neutral", "male", "female")
MEAN_STATURE_M = 1.66  # stature of the betas = 0 shape in the approximation above
STATURE_PER_BETA0_M = 0.1  # stature change per unit of betas[0]
_FOOT_JOINTS = tuple(SMPL_JOINTS.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot"))
_LEG_BONES = ((SMPL_JOINTS.index("left_knee"), SMPL_JOINTS.index("left_ankle")),
              (SMPL_JOINTS.index("right_knee"), SMPL_JOINTS.index("right_ankle")))


class BodyModelError(InputError):
    """A body-model file that cannot be used (one line naming the file and the reason)."""


def normalize_gender(gender: str | bytes | np.ndarray) -> str:
    """'neutral' / 'male' / 'female' from str, bytes or a 0-d array, also 'n' / 'm' / 'f'."""
    if isinstance(gender, np.ndarray):
        gender = gender.item()
    if isinstance(gender, bytes):
        gender = gender.decode("utf-8", errors="replace")
    if not isinstance(gender, str):
        raise InputError(f"gender must be a string, got {type(gender).__name__}")
    g = gender.strip().lower()
    for name in GENDERS:
        if g in (name, name[0]):
            return name
    raise InputError(f"unknown gender {gender!r} (expected neutral, male or female)")


@functools.cache
def _mean_joints() -> dict[str, np.ndarray]:
    """Rest joint positions (22, 3) per gender from the package's own asset."""
    asset = json.loads(SMPL_SKELETON_JSON.read_text())
    if tuple(asset["joint_names"]) != SMPL_JOINTS or tuple(asset["parents"]) != SMPL_PARENTS:
        raise RuntimeError(f"{SMPL_SKELETON_JSON}: joint names/parents disagree with the SMPL topology")
    return {g: np.asarray(asset["rest_joints"][g], dtype=np.float64) for g in GENDERS}


# The approximation's notice: what it says is the library's, how it is worded for the user (the option
# that avoids it) is the caller's (``word_notice``). Processes that convert one dataset together share
# one gate (``share_notice_gate``), so that the notice appears once per run.
APPROXIMATION = (f"the mean SMPL skeleton is scaled to the stature betas imply ({MEAN_STATURE_M} m + "
                 f"{STATURE_PER_BETA0_M} m * betas[0]), an approximation")
_notice_gate: Callable[[], bool] | None = None
_wording: Callable[[str], str] = "notice: no body model given: {}".format


def share_notice_gate(gate: Callable[[], bool]) -> None:
    """Let ``gate()`` (True only for the first caller across the processes that share it) decide."""
    global _notice_gate
    _notice_gate = gate


def word_notice(wording: Callable[[str], str]) -> None:
    """How the approximation's notice (``APPROXIMATION``) reads on stderr."""
    global _wording
    _wording = wording


@functools.cache
def _notice_approximation() -> None:
    if _notice_gate is not None and not _notice_gate():
        return
    print(_wording(APPROXIMATION), file=sys.stderr)


def _model_array(path: Path, model: NpzArrays, key: str, ndim: int) -> np.ndarray:
    if key not in model:
        raise BodyModelError(f"{path}: body model lacks '{key}' (needs J_regressor, v_template, shapedirs)")
    arr = model[key]
    if arr.ndim != ndim or not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
        raise BodyModelError(f"{path}: '{key}' must be a finite numeric {ndim}-d array, got {arr.dtype} {arr.shape}")
    return arr.astype(np.float64)


@functools.lru_cache(maxsize=4)
def _regressed_joints(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(J_regressor @ v_template (22, 3), J_regressor @ shapedirs (22, 3, B)) of a model file, cached:
    the joints are linear in betas, so only these small arrays are kept."""
    with open_npz(path, BodyModelError) as model:
        regressor = _model_array(path, model, "J_regressor", 2)
        template = _model_array(path, model, "v_template", 2)
        shapedirs = _model_array(path, model, "shapedirs", 3)
    verts = template.shape[0]
    if (regressor.shape[0] < NUM_JOINTS or regressor.shape[1] != verts or template.shape[1] != 3
            or shapedirs.shape[:2] != (verts, 3)):
        raise BodyModelError(f"{path}: inconsistent shapes J_regressor {regressor.shape}, "
                             f"v_template {template.shape}, shapedirs {shapedirs.shape}")
    body = regressor[:NUM_JOINTS]
    return body @ template, np.tensordot(body, shapedirs, axes=(1, 0))


def stature_scale(betas: np.ndarray) -> float:
    """Uniform scale of the mean skeleton for the stature that ``betas[0]`` implies."""
    beta0 = float(betas[0]) if betas.size else 0.0
    stature = MEAN_STATURE_M + STATURE_PER_BETA0_M * beta0
    if stature <= 0.5 * MEAN_STATURE_M:
        raise InputError(f"betas[0] = {beta0:g} implies an implausible stature of {stature:.2f} m")
    return stature / MEAN_STATURE_M


def joints_to_offsets(joints: np.ndarray) -> np.ndarray:
    """Parent-relative offsets (22, 3) of rest joint positions; offsets[0] is the pelvis position."""
    parents = np.asarray(SMPL_PARENTS[1:])
    offsets = joints.copy()
    offsets[1:] -= joints[parents]
    return offsets


def rest_offsets(gender: str | bytes = "neutral", betas: np.ndarray | None = None,
                 body_model: str | Path | None = None) -> np.ndarray:
    """Rest offsets (22, 3) in SMPL's y-up body frame; offsets[0] is the pelvis rest position.

    With ``body_model`` (a gendered model file) ``gender`` is not used and betas beyond the model's
    shape space are dropped; without it the gender's mean skeleton is scaled by :func:`stature_scale`
    and a one-line notice (once per process) says so when betas are non-zero.
    """
    betas = np.zeros(0) if betas is None else np.asarray(betas, dtype=np.float64).reshape(-1)
    if not np.isfinite(betas).all():
        raise InputError("betas hold NaN/Inf values")
    if body_model is not None:
        template, dirs = _regressed_joints(Path(body_model).expanduser().resolve())
        n = min(betas.size, dirs.shape[-1])
        return joints_to_offsets(template + dirs[..., :n] @ betas[:n])
    joints = _mean_joints()[normalize_gender(gender)]
    if np.any(betas != 0):
        _notice_approximation()
    return joints_to_offsets(joints * stature_scale(betas))


def rest_joints(offsets: np.ndarray) -> np.ndarray:
    """Rest joint positions (22, 3) in the body frame: forward kinematics of the zero pose."""
    offsets = np.asarray(offsets, dtype=np.float64)
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_JOINTS, 1))
    return human_fk(identity, offsets[0], offsets)[0]


def body_height(offsets: np.ndarray) -> float:
    """Rest-pose height (m) from the lowest ankle/foot joint up to the head joint.

    A joint height, not stature: the top of the head is some 0.15 m above the head joint.
    """
    joints = rest_joints(offsets)
    return float(joints[SMPL_JOINTS.index("head"), 1] - joints[list(_FOOT_JOINTS), 1].min())


def leg_length(offsets: np.ndarray) -> float:
    """Mean of the left and right thigh + shank bone lengths (hip to knee to ankle), in metres."""
    offsets = np.asarray(offsets, dtype=np.float64)
    return float(np.mean([np.linalg.norm(offsets[k]) + np.linalg.norm(offsets[a]) for k, a in _LEG_BONES]))
