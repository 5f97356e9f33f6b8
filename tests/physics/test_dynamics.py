"""Floor forces and the residual: what the floor can and cannot give a G1 (physics/dynamics.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from ikmr_cli.physics.checks import FAIL, PASS, check_trajectory
from ikmr_cli.physics.dynamics import pyramid, residual_bw, support_points
from ikmr_cli.robot.g1 import load_mj_model, load_spec
from ikmr_cli.robot.motion import RobotMotion

G = 9.81


@pytest.fixture(scope="module")
def home_qpos() -> np.ndarray:
    return load_mj_model().key("home").qpos.copy()


def standing(home_qpos: np.ndarray, frames: int = 40, fps: float = 30.0, accel_x: float = 0.0) -> RobotMotion:
    """The home pose held still, or carried rigidly with a constant forward acceleration (m/s^2)."""
    t = np.arange(frames) / fps
    root = np.tile(home_qpos[:3], (frames, 1))
    root[:, 0] += 0.5 * accel_x * t**2
    return RobotMotion(fps, root, np.tile(home_qpos[3:7], (frames, 1)), np.tile(home_qpos[7:], (frames, 1)), "crafted")


def test_pyramid_edges_are_unit_and_inside_the_cone():
    e = pyramid(0.8)
    assert np.allclose(np.linalg.norm(e, axis=0), 1.0)
    assert np.allclose(np.hypot(e[0], e[1]) / e[2], 0.8)


def test_support_points_are_corners_of_the_sole():
    spec = load_spec()
    idx = support_points(spec, "left")
    xy = spec.soles["left"].points[:, :2]
    assert len(idx) == 6
    # The six corners keep nearly all of the sole's support area (seen from below).
    assert ConvexHull(xy[idx]).volume > 0.85 * ConvexHull(xy).volume


def test_residual_counts_moments_at_the_lever():
    r = np.array([[3.0, 0, 4.0, 0, 0, 0], [0, 0, 0, 0, 0, 10.0]])
    assert residual_bw(r, 5.0, 1.0) == pytest.approx([1.0, 2.0])
    assert residual_bw(r, 5.0, 2.0) == pytest.approx([1.0, 1.0])


def test_standing_still_is_feasible_and_in_the_air_needs_one_body_weight(home_qpos):
    report = check_trajectory(standing(home_qpos))
    assert report.result("dynamic_feasibility").status == PASS
    assert report.series["residual_bw"].max() < 1e-3
    lifted = standing(home_qpos)
    lifted.root_pos[:, 2] += 0.1  # 10 cm up: no sole within the 3 cm band
    report = check_trajectory(lifted)
    assert report.result("dynamic_feasibility").status == FAIL
    assert report.series["residual_bw"] == pytest.approx(1.0, abs=1e-3)


def test_a_gentle_push_is_feasible_a_hard_one_needs_the_centre_of_pressure_outside_the_feet(home_qpos):
    # 0.05 g forward: the centre of pressure moves ~4 cm toward the toes, inside the sole.
    gentle = check_trajectory(standing(home_qpos, accel_x=0.05 * G)).series["residual_bw"]
    assert np.median(gentle) < 0.01
    # 0.5 g: friction could give it (mu 0.8) but the centre of pressure would be ~35 cm ahead of the ankles.
    hard = check_trajectory(standing(home_qpos, accel_x=0.5 * G)).series["residual_bw"]
    assert np.median(hard) > 0.1
    # 2 g: beyond the friction cone as well.
    slide = check_trajectory(standing(home_qpos, accel_x=2.0 * G)).series["residual_bw"]
    assert np.median(slide) > np.median(hard) + 0.5


def test_floor_forces_carry_the_weight_so_standing_torques_are_small(home_qpos):
    report = check_trajectory(standing(home_qpos))
    spec = load_spec()
    ratio = np.abs(report.series["torque"]) / spec.effort_limit
    assert ratio.max() < 0.3
