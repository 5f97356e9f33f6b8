"""metrics.py on constructed trajectories whose answers are known by hand (each would fail if off by dt)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ikmr_cli import metrics

FPS = 30.0


def test_constant_acceleration_joint_has_stated_acceleration_and_zero_jerk():
    t = np.arange(90) / FPS
    q = np.stack([0.5 * 2.0 * t**2, -0.5 * 4.0 * t**2], axis=1)  # 2 rad/s^2 and -4 rad/s^2
    assert metrics.mean_joint_acceleration(q, FPS) == pytest.approx(3.0, rel=1e-9)
    assert metrics.mean_joint_jerk(q, FPS) == pytest.approx(0.0, abs=1e-6)
    # The same joint sampled at another rate has the same acceleration (dt is accounted for).
    t50 = np.arange(150) / 50.0
    assert metrics.mean_joint_acceleration(t50[:, None] ** 2, 50.0) == pytest.approx(2.0, rel=1e-9)


def test_cubic_joint_has_stated_jerk_in_numpy_and_torch():
    t = np.arange(60) / FPS
    q = (1.5 * t**3)[:, None]  # jerk 9 rad/s^3
    assert metrics.mean_joint_jerk(q, FPS) == pytest.approx(9.0, rel=1e-6)
    assert metrics.mean_joint_jerk(torch.tensor(q), FPS) == pytest.approx(9.0, rel=1e-6)
    assert metrics.mean_joint_acceleration(torch.tensor(q), FPS) == pytest.approx(
        metrics.mean_joint_acceleration(q, FPS)
    )


def test_foot_moving_one_cm_per_frame_in_contact_skates_at_that_speed():
    T = 40
    foot = np.zeros((T, 2, 3))
    foot[:, 0, 0] = 0.01 * np.arange(T)  # left foot slides 1 cm/frame on the floor
    foot[:, 1, 2] = 0.0  # right foot planted
    contact = metrics.foot_contact(foot[..., 2], FPS)
    assert contact.all()
    speed = metrics.foot_sliding_speed(foot, contact, FPS)
    assert speed[:, 0] == pytest.approx(np.full(T - 1, 0.30))  # m/s
    assert metrics.foot_skating(foot[:, :1], contact[:, :1], FPS) == pytest.approx(30.0)  # cm/s
    assert metrics.foot_skating(foot, contact, FPS) == pytest.approx(15.0)


def test_foot_in_the_air_is_not_in_contact_and_does_not_skate():
    T = 30
    foot = np.zeros((T, 1, 3))
    foot[:, 0, 0] = 0.05 * np.arange(T)
    foot[:, 0, 2] = 0.2  # swing foot 20 cm up
    contact = metrics.foot_contact(foot[..., 2], FPS)
    assert not contact.any()
    assert metrics.foot_skating(foot, contact, FPS) == 0.0
    # A foot crossing the floor band at 1 m/s vertical speed is not counted as contact either.
    z = (np.arange(T) / FPS - 0.01)[:, None]  # rising at 1 m/s through z = -0.01 .. 0.03
    assert (z[:2] <= 0.03).all() and not metrics.foot_contact(z, FPS)[:2].any()


def test_key_body_error_in_cm():
    target = np.zeros((10, 4, 3))
    pred = target.copy()
    pred[..., 1] = 0.02  # 2 cm everywhere
    pred[:, 0, 1] = 0.10  # one body off by 10 cm
    err = metrics.key_body_error(pred, target)
    assert err.mean_cm == pytest.approx((3 * 2 + 10) / 4)
    assert err.p95_cm == pytest.approx(10.0)


def test_joint_limit_violations_fraction_and_worst():
    q = np.zeros((20, 3))
    q[5:10, 1] = 1.3  # limit 1.0 -> 0.3 excess
    q[15, 2] = -1.1
    v = metrics.joint_limit_violations(q, -np.ones(3), np.ones(3))
    assert v.frame_fraction == pytest.approx(6 / 20)
    assert v.worst_excess_rad == pytest.approx(0.3)
    assert metrics.joint_limit_violations(
        q, -np.ones(3), np.ones(3), tol=0.2
    ).frame_fraction == pytest.approx(5 / 20)


def test_ground_penetration():
    z = np.zeros(10)
    z[3] = -0.05
    g = metrics.ground_penetration(z, tol=0.01)
    assert g.frame_fraction == pytest.approx(0.1)
    assert g.worst_depth_cm == pytest.approx(5.0)


def test_akte_and_mkja():
    T = 30
    clean = np.zeros((T, 7, 3))
    noisy = clean.copy()
    noisy[..., 0] = 0.03
    noisy[..., 1] = 0.04
    assert metrics.akte(clean, noisy) == pytest.approx(0.05)
    assert metrics.akte(torch.tensor(clean), torch.tensor(noisy)) == pytest.approx(0.05)
    t = np.arange(T) / FPS
    pos = np.zeros((T, 2, 3))
    pos[:, :, 0] = 0.5 * 3.0 * t[:, None] ** 2  # 3 m/s^2 along x
    pos[:, :, 2] = 0.5 * 4.0 * t[:, None] ** 2  # 4 m/s^2 along z
    assert metrics.mkja(pos, FPS) == pytest.approx(5.0)


def test_seam_jerk_ratio():
    t = np.arange(120) / FPS
    cubic = (t**3)[:, None]
    assert metrics.seam_jerk_ratio(cubic, FPS, [60], overlap=8) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    noisy = cubic + 1e-4 * rng.standard_normal(cubic.shape)
    kinked = noisy.copy()
    kinked[60:] += 0.05  # a step at the seam
    assert metrics.seam_jerk_ratio(kinked, FPS, [60], overlap=8) > 5.0
    with pytest.raises(ValueError):
        metrics.seam_jerk_ratio(cubic, FPS, [], overlap=8)


def test_throughput():
    assert metrics.throughput(300, 2.0) == 150.0
    with pytest.raises(ValueError):
        metrics.throughput(10, 0.0)
