"""The RobotMotion record: a G1 trajectory in the joint order of ``dof_order``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RobotMotion:
    """A G1 clip: floating base (z-up world, metres, wxyz) plus 29 joint angles (rad)."""

    fps: float
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) wxyz
    dof_pos: np.ndarray  # (T, 29)
    source: str = ""
    contacts: np.ndarray | None = None  # (T, 2) bool: left/right foot stance of the source, when known

    @property
    def num_frames(self) -> int:
        return int(self.dof_pos.shape[0])
