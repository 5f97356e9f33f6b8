"""Fixtures of the model tests: re-encoding a clip without changing its motion."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import SMPL_PARENTS, HumanMotion

PARENTS = np.asarray(SMPL_PARENTS)


def _mats(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(*q.shape[:-1], 3, 3)


def _quats(r: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(*r.shape[:-2], 4)


def _reexpress(m: HumanMotion, c: np.ndarray) -> HumanMotion:
    """The same motion with each joint's frame turned by a constant rotation c[j] (22, 3, 3).

    FK: pos_k = pos_p + G_p off_k, G_k = G_p R_k. With G'_j = G_j c_j the positions stay if
    off'_k = c_p^T off_k, and R'_j = c_p^T R_j c_j (R'_0 = R_0 c_0): another rest pose and bone axes.
    """
    r = _mats(np.asarray(m.quats, dtype=np.float64))
    new = np.empty_like(r)
    new[:, 0] = r[:, 0] @ c[0]
    new[:, 1:] = c[PARENTS[1:]].transpose(0, 2, 1) @ r[:, 1:] @ c[1:]
    off = np.array(m.offsets, dtype=np.float64)
    off[1:] = (c[PARENTS[1:]].transpose(0, 2, 1) @ off[1:, :, None])[..., 0]
    return HumanMotion(fps=m.fps, root_pos=np.array(m.root_pos), quats=_quats(new), offsets=off)



@pytest.fixture(scope="session")
def reexpress() -> Callable[[HumanMotion, np.ndarray], HumanMotion]:
    """``reexpress(motion, c)``: the same motion with each joint's frame turned by c[j] (22, 3, 3)."""
    return _reexpress
