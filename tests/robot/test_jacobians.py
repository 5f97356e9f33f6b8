"""The refinement's geometric Jacobians against finite differences, and closest points of segments."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.robot import jacobians, refine
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses

KIN64 = G1Kinematics(dtype=torch.float64)


def _frame(motion: RobotMotion):
    s = refine.structure(KIN64)
    root, quat, dof = (KIN64.tensor(x) for x in (motion.root_pos, motion.root_quat, motion.dof_pos))
    pos, bq = KIN64.forward(root, quat, dof)
    return s, root, pos, *jacobians.hinge_axes(pos, tf.quaternion_to_matrix(bq), s.joint_body, s.axis)


def _random_motion(seed: int) -> RobotMotion:
    rng = np.random.default_rng(seed)
    spec = KIN64.spec
    return RobotMotion(30.0, rng.normal(0, 0.3, (1, 3)), tf.random_quaternions(1, dtype=torch.float64).numpy(),
                       rng.uniform(spec.lower, spec.upper, (1, 29)))


def _moved(motion: RobotMotion, step: np.ndarray) -> RobotMotion:
    return replace(motion, root_pos=motion.root_pos + step[:3], dof_pos=motion.dof_pos + step[6:],
                   root_quat=tf.quaternion_multiply(tf.axis_angle_to_quaternion(torch.tensor(step[3:6])),
                                                    torch.tensor(motion.root_quat)).numpy())


def test_point_jacobian_matches_finite_differences() -> None:
    motion = _random_motion(0)
    s, root, pos, axes, moment = _frame(motion)
    bodies = torch.arange(len(KIN64.body_names))
    jac = jacobians.point_jacobian(pos, bodies, root, axes, moment, s.moves)[0].numpy()  # (B, 3, V)
    eps = 1e-6
    for v in range(refine.NUM_VARS):
        step = np.zeros(refine.NUM_VARS)
        step[v] = eps
        numeric = (body_poses(_moved(motion, step), KIN64)[0][0] - pos[0].numpy()) / eps
        np.testing.assert_allclose(jac[:, :, v], numeric, atol=1e-5, err_msg=f"variable {v}")


def test_separation_jacobian_matches_finite_differences() -> None:
    """d(n . (p1 - p2)) for points on the left hand and the torso, n fixed: every column."""
    motion = _random_motion(1)
    s, root, pos, axes, moment = _frame(motion)
    one, two = KIN64.body_index("left_wrist_yaw_link"), KIN64.body_index("torso_link")
    n = torch.tensor([[0.6, 0.0, 0.8]], dtype=torch.float64)
    jac = jacobians.separation_jacobian(pos[:, one], pos[:, two], torch.tensor([one]), torch.tensor([two]), n,
                                        root, axes, moment, s.moves)[0].numpy()
    eps = 1e-6
    for v in range(refine.NUM_VARS):
        step = np.zeros(refine.NUM_VARS)
        step[v] = eps
        moved = body_poses(_moved(motion, step), KIN64)[0][0]
        numeric = n[0].numpy() @ ((moved[one] - moved[two]) - (pos[0, one] - pos[0, two]).numpy()) / eps
        assert abs(jac[v] - numeric) < 1e-5, f"variable {v}"


def test_closest_points_of_segments() -> None:
    p1, q1 = torch.tensor([[0.0, 0, 0]]), torch.tensor([[1.0, 0, 0]])
    p2, q2 = torch.tensor([[0.5, -1, 1]]), torch.tensor([[0.5, 1, 1]])
    c1, c2 = jacobians.closest_points(p1, q1, p2, q2)
    assert c1.tolist() == [[0.5, 0, 0]] and c2.tolist() == [[0.5, 0, 1]]
    c1, c2 = jacobians.closest_points(p1, q1, torch.tensor([[2.0, 0, 1]]), torch.tensor([[2.0, 0, 1]]))  # a point
    assert c1.tolist() == [[1.0, 0, 0]] and c2.tolist() == [[2.0, 0, 1]]
