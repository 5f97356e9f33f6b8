"""``mirror_robot``: the mirrored G1 trajectory is the mirror image of the original body by body.

The reflection is through the world x-z plane (y -> -y) and swaps each left body with its right one,
so G1 forward kinematics of the mirrored clip must put every body at the reflected position of its
counterpart in the original. Measured (float64 FK, random root poses and in-limit joints): 0 m on the
legs, waist and torso; exactly 1.0e-5 m on every arm body, because the project's MJCF
(assets/g1/g1.xml) itself is not quite symmetric there: left_shoulder_pitch_link sits at y = 0.10022,
right_shoulder_pitch_link at y = -0.10021.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import load_spec
from ikmr_cli.robot.mirror import mirror_robot
from ikmr_cli.robot.motion import RobotMotion

N = 64


def _counterpart(name: str) -> str:
    for a, b in (("left_", "right_"), ("right_", "left_")):
        if name.startswith(a):
            return b + name[len(a):]
    return name


@pytest.fixture(scope="module")
def kin() -> G1Kinematics:
    return G1Kinematics(dtype=torch.float64)


def _random_motion(seed: int) -> RobotMotion:
    """N frames of random in-limit joint angles and random root poses (any orientation)."""
    rng = np.random.default_rng(seed)
    spec = load_spec()
    return RobotMotion(fps=30.0, root_pos=rng.normal(scale=2.0, size=(N, 3)),
                       root_quat=Rotation.random(N, random_state=seed).as_quat(scalar_first=True),
                       dof_pos=rng.uniform(spec.lower, spec.upper, size=(N, 29)))


def _body_positions(kin: G1Kinematics, m: RobotMotion) -> np.ndarray:
    pos, _ = kin.forward(*(torch.as_tensor(np.asarray(a, dtype=np.float64)) for a in (m.root_pos, m.root_quat, m.dof_pos)))
    return pos.numpy()


@pytest.mark.parametrize("seed", [0, 1])
def test_mirrored_bodies_are_the_reflected_counterparts(kin, seed):
    m = _random_motion(seed)
    names = kin.body_names
    swap = [names.index(_counterpart(n)) for n in names]
    assert sorted(swap) == list(range(len(names))) and swap != list(range(len(names)))  # a real permutation
    expected = _body_positions(kin, m)[:, swap] * np.array([1.0, -1.0, 1.0])
    err = np.linalg.norm(_body_positions(kin, mirror_robot(m)) - expected, axis=-1).max(axis=0)  # (B,) m
    arm = np.array(["shoulder" in n or "elbow" in n or "wrist" in n for n in names])
    assert err[~arm].max() < 1e-9, f"legs/torso: mirrored FK is off the reflected counterparts by {err[~arm].max():.3g} m"
    assert err[arm].max() < 2e-5, f"arms: mirrored FK is off the reflected counterparts by {err[arm].max():.3g} m"


def test_mirrored_joints_stay_inside_the_limits():
    spec = load_spec()
    m = _random_motion(2)
    # the limit corners themselves too: each joint at its lower, then its upper limit
    m.dof_pos = np.concatenate([m.dof_pos, spec.lower[None], spec.upper[None]])
    m.root_pos, m.root_quat = (np.concatenate([a, a[:2]]) for a in (m.root_pos, m.root_quat))
    mirrored = mirror_robot(m).dof_pos
    assert mirrored.shape == m.dof_pos.shape
    assert np.all(mirrored >= spec.lower - 1e-9) and np.all(mirrored <= spec.upper + 1e-9)


def test_mirroring_twice_is_the_identity():
    m = _random_motion(3)
    back = mirror_robot(mirror_robot(m))
    np.testing.assert_allclose(back.dof_pos, m.dof_pos, atol=1e-12)
    np.testing.assert_allclose(back.root_pos, m.root_pos, atol=1e-12)
    # q and -q are one rotation: compare the rotations, not the signs
    ang = (Rotation.from_quat(back.root_quat, scalar_first=True).inv()
           * Rotation.from_quat(m.root_quat, scalar_first=True)).magnitude()
    assert ang.max() < 1e-9
    assert np.all(back.root_quat[:, 0] >= 0)  # the mirror returns the w >= 0 representative
