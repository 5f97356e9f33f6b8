"""The root's height through stance and flight: stance on the floor, flights on a free fall at g."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.flight import FLIGHT_MAX_S, GRAVITY, ballistic_arc, grounding_shift, levelled
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import ground_aligned_arrays, grounded_body_positions, sole_heights

FPS = 30.0
BAND = 0.05


def test_ballistic_arc_falls_at_g_and_meets_both_ends() -> None:
    arc = ballistic_arc(0.70, 0.75, 9, FPS)
    path = np.concatenate([[0.70], arc, [0.75]])
    np.testing.assert_allclose(np.diff(path, 2) * FPS ** 2, -GRAVITY, rtol=1e-9)
    # the apex over the chord of a 10-frame (1/3 s) flight: g T^2 / 8
    chord = np.linspace(0.70, 0.75, 11)
    assert (path - chord).max() == pytest.approx(GRAVITY * (10 / FPS) ** 2 / 8, rel=0.02)


def _clip(t: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root heights, lowest sole heights and flight of a jump whose root hardly rises (the network's)."""
    root_z = np.full(t, 0.80)
    lowest = np.full(t, 0.01)
    flight = np.zeros(t, bool)
    flight[15:25] = True
    root_z[15:25] += 0.05 * np.sin(np.linspace(0, np.pi, 10))
    lowest[15:25] = 0.20  # the legs tucked up
    return root_z, lowest, flight


def test_levelled_goals_keep_their_motion_at_the_level_of_the_other_track() -> None:
    """A walk's 2 Hz bob in the goals, another track 3 cm higher with its own faster bob and, in a flight,
    50 cm higher: the goals keep their bob and move up by the 3 cm; the flight does not lift them."""
    t = np.arange(300) / FPS
    goal = 0.75 + 0.01 * np.sin(2 * np.pi * 2.0 * t)
    other = goal + 0.03 + 0.01 * np.sin(2 * np.pi * 3.0 * t)
    flight = (t > 4.0) & (t < 4.5)
    other[flight] += 0.5
    out = levelled(goal, other, flight, FPS, 3.0)
    np.testing.assert_allclose(out - goal, 0.03, atol=4e-3)
    np.testing.assert_array_equal(levelled(goal, other, flight, FPS, 0.0), goal)
    w = (~flight).astype(np.float64)
    sigma = 3.0 * FPS
    want = goal + gaussian_filter1d((other - goal) * w, sigma, mode="nearest") / np.maximum(
        gaussian_filter1d(w, sigma, mode="nearest"), 1e-9)
    assert out.tobytes() == want.tobytes()  # both low-passes are scipy's, to the bit


def test_grounding_shift_puts_stance_on_the_floor_and_flights_on_a_free_fall() -> None:
    root_z, lowest, flight = _clip()
    dz = grounding_shift(lowest, root_z, flight, FPS, BAND)
    z = root_z - dz
    np.testing.assert_allclose((lowest - dz)[~flight], 0.0, atol=1e-12)  # stance soles on the floor
    acc = np.diff(z[14:26], 2) * FPS ** 2
    np.testing.assert_allclose(acc, -GRAVITY, rtol=1e-9)  # take-off frame to landing frame: one free fall
    assert (z[15:25] - 0.79).max() == pytest.approx(GRAVITY * (11 / FPS) ** 2 / 8, rel=0.01)
    assert (lowest - dz).min() >= -1e-12
    # without phases, the band rule: a tucked frame keeps only what lies above the band
    np.testing.assert_allclose(grounding_shift(lowest, root_z, None, FPS, BAND), np.minimum(lowest, BAND))


def test_grounding_shift_never_puts_a_flight_sole_below_the_floor() -> None:
    root_z, lowest, flight = _clip()
    lowest[15:25] = 0.01  # legs hanging straight down: the arc would put them through the floor
    root_z[15:25] = 0.60
    z = root_z - grounding_shift(lowest, root_z, flight, FPS, BAND)
    heights = lowest - (root_z - z)
    assert heights.min() >= -1e-12


def test_grounding_shift_leaves_long_and_unfinished_flights_to_the_band() -> None:
    t = 120
    root_z, lowest = np.full(t, 0.8), np.full(t, 0.01)
    long = np.zeros(t, bool)
    frames = int(FLIGHT_MAX_S * FPS) + 5  # hanging from a bar: no free fall lasts this long
    long[30:30 + frames] = True
    lowest[30:30 + frames] = 0.4
    np.testing.assert_allclose(grounding_shift(lowest, root_z, long, FPS, BAND), np.minimum(lowest, BAND))
    edge = np.zeros(t, bool)
    edge[:10] = True  # a flight that starts before the clip does: no take-off to start the arc from
    lowest[:10] = 0.3
    np.testing.assert_allclose(grounding_shift(lowest, root_z, edge, FPS, BAND), np.minimum(lowest, BAND))


def test_ground_aligned_arrays_follow_the_flight_arc() -> None:
    """On FK: the grounded pelvis of a source flight falls at g between the stance frames around it."""
    kin = G1Kinematics()
    t = 40
    root = np.zeros((t, 3))
    root[:, 2] = 0.80
    root[15:25, 2] += 0.03  # the root rises 3 cm: a flattened jump
    motion = RobotMotion(fps=FPS, root_pos=root, root_quat=np.tile([1.0, 0, 0, 0], (t, 1)),
                         dof_pos=np.zeros((t, 29)))
    flight = np.zeros(t, bool)
    flight[15:25] = True
    (done, arrays), = ground_aligned_arrays([motion], kin, contact_band=BAND, flight=[flight])
    soles = sole_heights(done, kin)
    np.testing.assert_allclose(soles[~flight], 0.0, atol=1e-5)
    z = done.root_pos[:, 2]
    np.testing.assert_allclose(np.diff(z[14:26], 2) * FPS ** 2, -GRAVITY, rtol=1e-4)
    assert soles[flight].min() > 0.05  # the body has left the floor
    np.testing.assert_allclose(arrays["body_pos_w"], grounded_body_positions([motion], kin, BAND, [flight])[0],
                               atol=1e-6)
    with pytest.raises(ValueError, match="contact band"):
        ground_aligned_arrays([motion], kin, flight=[flight])
