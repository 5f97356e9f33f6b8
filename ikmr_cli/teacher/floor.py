"""A mink limit that keeps every sole point of the G1 at or above the floor (z = 0).

mink's ``CollisionAvoidanceLimit`` linearises one closest point per geom pair. A foot capsule lying
flat on the plane has no unique closest point, so a step that tilts the foot about that point dips
the capsule's other end under the floor unchecked (measured: 4 cm in one step). This limit has one
row per capsule end point instead (``G1Spec.soles``, which describe the sole exactly): the point's
height minus its radius may shrink by at most ``gain`` times itself in one step, and never below 0.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint

from ikmr_cli.robot.g1 import G1Spec


class FloorLimit(mink.Limit):
    """Sole points stay at or above z = 0: ``-J_z dq <= gain * (z - radius)`` for every point."""

    def __init__(self, model: mujoco.MjModel, spec: G1Spec, gain: float = 0.5) -> None:
        self.model = model
        self.gain = gain
        self.body_ids = np.concatenate([np.full(len(s.points), model.body(s.body).id) for s in spec.soles.values()])
        self.local = np.concatenate([s.points for s in spec.soles.values()])
        self.radius = np.concatenate([s.radius for s in spec.soles.values()])
        self._jacp = np.zeros((3, model.nv))

    def heights(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """World positions (P, 3) of the sole points and their lowest heights (P,) above the floor."""
        rot = data.xmat[self.body_ids].reshape(-1, 3, 3)
        world = data.xpos[self.body_ids] + np.einsum("pij,pj->pi", rot, self.local)
        return world, world[:, 2] - self.radius

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        data = configuration.data
        world, height = self.heights(data)
        rows = np.empty((len(world), self.model.nv))
        for i, (point, body) in enumerate(zip(world, self.body_ids, strict=True)):
            mujoco.mj_jac(self.model, data, self._jacp, None, point, body)
            rows[i] = -self._jacp[2]
        return Constraint(G=rows, h=self.gain * np.maximum(height, 0.0))
