"""The floor limit: one row per sole point, a step may not take a point below z = 0."""

from __future__ import annotations

import mink
import numpy as np

from ikmr_cli.teacher.ik import ik_solver


def test_a_foot_on_the_floor_may_rise_but_not_sink():
    solver = ik_solver()
    config = mink.Configuration(solver.model)
    q = solver.home.copy()
    config.update(q)
    _, height = solver.floor.heights(config.data)
    q[2] -= height.min()  # lowest sole point exactly on the floor
    config.update(q)
    cons = solver.floor.compute_qp_inequalities(config, 0.01)
    assert cons.G.shape == (len(solver.floor.radius), solver.model.nv)
    down, up = np.zeros(solver.model.nv), np.zeros(solver.model.nv)
    down[2], up[2] = -0.01, 0.01  # the floating base moved 1 cm down / up
    assert (cons.G @ down > cons.h + 1e-9).any()
    assert (cons.G @ up <= cons.h + 1e-9).all()
    np.testing.assert_allclose(cons.h.min(), 0.0, atol=1e-9)
