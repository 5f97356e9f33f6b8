"""The optimisation retargeter: differential IK with mink from scaled human keypoints to the G1.

Per frame: frame tasks pull the key bodies to the scaled keypoints (position) and to the human's
segment orientations mapped through the rest-pose relation (orientation); a posture task keeps the
redundant joints near the standing pose; joint-position, joint-velocity and arm-versus-torso/thigh
collision limits bound every step. Frame t starts from the solution of frame t-1 and iterates until
the key-body error stops decreasing. The first frame starts from the standing pose turned to the
human's heading, so a clip that starts facing away from +x converges like any other.

Rest-pose relation: with every SMPL joint at rest (T-pose, facing +x) and the G1 in its matching rest
configuration (solved once with the same tasks: the configuration nearest the standing pose that puts
the key bodies on the scaled rest keypoints), body b's world frame is ``G_b`` and the human joint's is
``SMPL_REST_TO_WORLD``. The fixed offset ``C_b = SMPL_REST_TO_WORLD^T G_b`` then maps any human global
rotation ``R_j`` to the G1 link target ``R_j C_b``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from functools import lru_cache

import mink
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import ARM_GEOMS, BODY_GEOMS, load_mj_model, load_spec
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import clamp_to_limits, ground_align
from ikmr_cli.teacher import contact
from ikmr_cli.teacher.contact import plant_feet
from ikmr_cli.teacher.floor import FloorLimit
from ikmr_cli.teacher.scaling import (
    KEY_LINKS,
    KEY_NAMES,
    compute_scaling,
    human_keypoints,
    scale_positions,
    scaled_keypoints,
)

# (position cost, orientation cost) per keypoint; the rest of KEY_NAMES only serve the error figures.
# The ankles outweigh the pelvis and knees: in stance the scaled hip-to-ankle distance often exceeds
# the G1's straight leg (cmu_02_01_walk: median 0.625 m, p90 0.68 m vs 0.624 m), and with equal costs
# the compromise left the planted foot 2 cm up in the air; now the pelvis gives way instead.
TASK_COSTS: dict[str, tuple[float, float]] = {
    "pelvis": (1.0, 0.5),
    "torso": (0.0, 0.2),
    "left_shoulder": (1.0, 0.0),
    "right_shoulder": (1.0, 0.0),
    "left_knee": (0.1, 0.0),
    "right_knee": (0.1, 0.0),
    "left_ankle": (4.0, 0.6),
    "right_ankle": (4.0, 0.6),
    "left_elbow": (0.5, 0.0),
    "right_elbow": (0.5, 0.0),
    "left_wrist": (1.0, 0.1),
    "right_wrist": (1.0, 0.1),
}
# m/s: a low ankle faster than this between two slower frames is stepping, not standing
# (``planted_feet``); the source contacts' own exit speed (``contact.EXIT``)
SHUFFLE_SPEED = 0.8
# Rest pose: the trunk's orientation cost, high enough that the heavy ankle tasks cannot tilt it.
REST_UPRIGHT_COST = 10.0


@dataclass(frozen=True)
class IKConfig:
    """Solver settings. ``tol`` (m): stop a frame's iterations when the RMS key-body position error
    falls by less than this; ``max_iters`` per frame (the joint-velocity budget of one frame is split
    evenly over them); ``first_iters`` for the first frame, which starts from the standing pose."""

    max_iters: int = 4
    first_iters: int = 60
    tol: float = 1e-4
    posture_cost: float = 1e-2
    damping: float = 1e-3
    max_step: float = 0.4  # rad a joint may move in one frame (below the checker's 0.5 rad jump)
    arm_clearance: float = 0.03  # m kept between arm and torso/pelvis/hip/thigh capsules
    collisions: bool = True
    solver: str = "daqp"


class IKSolver:
    """mink tasks and limits on one G1 model; one instance per process, reused clip after clip."""

    def __init__(self, cfg: IKConfig) -> None:
        self.cfg = cfg
        self.model = load_mj_model()
        self.spec = load_spec()
        names = [self.model.joint(j).name for j in range(1, self.model.njnt)]
        if tuple(names) != self.spec.joint_names:
            raise ValueError("G1 MJCF joint order differs from dof_order")
        self.config = mink.Configuration(self.model)
        self._rest_cache: dict[bytes, np.ndarray] = {}
        self.keys = [KEY_NAMES.index(n) for n in TASK_COSTS]
        self.tasks = [
            mink.FrameTask(frame_name=KEY_LINKS[k], frame_type="body", position_cost=pc, orientation_cost=oc)
            for k, (pc, oc) in zip(self.keys, TASK_COSTS.values(), strict=True)
        ]
        self.pos_weight = np.array([pc for pc, _ in TASK_COSTS.values()])
        self.body_ids = np.array([self.model.body(KEY_LINKS[k]).id for k in self.keys])
        self.home = self.model.key("home").qpos.copy()
        self.posture = mink.PostureTask(model=self.model, cost=cfg.posture_cost)
        self.posture.set_target(self.home)
        self.config_limit = mink.ConfigurationLimit(model=self.model)
        self.velocity_limit = mink.VelocityLimit(
            model=self.model, velocities=dict(zip(self.spec.joint_names, self.spec.vel_limit, strict=True))
        )
        self.motor_vel = self.velocity_limit.limit.copy()
        pairs = [(list(ARM_GEOMS[side]), list(BODY_GEOMS)) for side in ARM_GEOMS]
        # mink bounds one step's displacement by gain * (distance - clearance) / dt; ``solve`` sets the
        # gain to 0.5 * dt of the step so that a step closes at most half of the gap.
        self.collision = mink.CollisionAvoidanceLimit(
            model=self.model, geom_pairs=pairs, minimum_distance_from_collisions=cfg.arm_clearance,
            collision_detection_distance=0.1,
        )
        # The soles never go below the floor: a pitched or rolled foot at a planted ankle target would
        # otherwise dip its toe or heel under z = 0, and grounding the clip by its lowest sole point
        # would then lift every planted foot off the floor.
        self.floor = FloorLimit(self.model, self.spec)

    def _set_targets(self, pos: np.ndarray, rot: np.ndarray) -> None:
        for task, k in zip(self.tasks, self.keys, strict=True):
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot[k]), pos[k]))

    def _error(self, pos: np.ndarray) -> float:
        diff = self.config.data.xpos[self.body_ids] - pos[self.keys]
        return float(np.sqrt(np.sum(self.pos_weight * np.sum(diff * diff, axis=-1)) / self.pos_weight.sum()))

    def solve(self, pos: np.ndarray, rot: np.ndarray, iters: int, dt: float | None) -> np.ndarray:
        """Iterate from the current configuration towards the targets; ``dt`` (s) is the frame
        period whose joint-velocity budget the iterations share, None for the unconstrained first frame."""
        self._set_targets(pos, rot)
        step_dt = (dt if dt is not None else 1.0) / iters
        limits: list[mink.Limit] = [self.config_limit]
        if dt is not None:  # the motor limit, or max_step per frame where that is tighter (no flips)
            self.velocity_limit.limit = np.minimum(self.motor_vel, self.cfg.max_step / dt)
            limits.append(self.velocity_limit)
        limits.append(self.floor)
        if self.cfg.collisions:
            self.collision.gain = 0.5 * step_dt
            limits.append(self.collision)
        tasks = [*self.tasks, self.posture]
        err = self._error(pos)
        for _ in range(iters):
            vel = mink.solve_ik(
                self.config, tasks, step_dt, solver=self.cfg.solver, damping=self.cfg.damping, limits=limits
            )
            self.config.integrate_inplace(vel, step_dt)
            new_err = self._error(pos)
            if err - new_err < self.cfg.tol:
                break
            err = new_err
        return self.config.data.qpos.copy()

    def start(self, root_pos: np.ndarray, root_rot: np.ndarray) -> None:
        """Standing pose at ``root_pos``, turned to the heading (yaw) of ``root_rot``."""
        q = self.home.copy()
        yaw = Rotation.from_matrix(root_rot).as_euler("ZYX")[0]
        q[:3] = root_pos
        q[3:7] = Rotation.from_euler("z", yaw).as_quat(scalar_first=True)
        self.config.update(q)

    def rest_pose(self, offsets: np.ndarray) -> np.ndarray:
        """The G1 configuration (nq,) matching the SMPL rest pose of ``offsets``: solved with the key
        positions and the upright pelvis/torso only, the posture pulling to the joint zero, so the limb
        frames (feet, hands) are what it derives, not inputs. Cached per skeleton."""
        key = np.asarray(offsets, dtype=np.float64).tobytes()
        if key not in self._rest_cache:
            self._rest_cache[key] = self._solve_rest(offsets)
        return self._rest_cache[key]

    def _solve_rest(self, offsets: np.ndarray) -> np.ndarray:
        quats = np.tile([1.0, 0.0, 0.0, 0.0], (1, NUM_JOINTS, 1))
        quats[0, 0] = SMPL_REST_TO_WORLD.as_quat(scalar_first=True)
        rest = HumanMotion(fps=30.0, root_pos=np.array([[0.0, 0.0, 1.0]]), quats=quats, offsets=offsets)
        human_pos, _ = human_keypoints(rest)
        pos = scale_positions(human_pos, rest.root_pos, compute_scaling(offsets, self.model))[0]
        saved = [t.cost[3:].copy() for t in self.tasks]
        for t, name in zip(self.tasks, TASK_COSTS, strict=True):  # upright trunk, free limb frames
            t.set_orientation_cost(REST_UPRIGHT_COST if name in ("pelvis", "torso") else 0.0)
        zero = self.home.copy()
        zero[7:] = 0.0
        self.posture.set_target(zero)  # twists that positions leave free stay at the joint zero
        upright = np.tile(np.eye(3), (len(KEY_NAMES), 1, 1))
        self.start(pos[0], upright[0])
        q = self.solve(pos, upright, self.cfg.first_iters, None)
        self.posture.set_target(self.home)
        for t, c in zip(self.tasks, saved, strict=True):
            t.set_orientation_cost(c)
        return q

    def rest_offsets(self, offsets: np.ndarray) -> np.ndarray:
        """``C_b`` (K, 3, 3): the rotation from each human key joint's frame to its G1 link's frame."""
        return SMPL_REST_TO_WORLD.as_matrix().T @ body_rotations(self.model, self.rest_pose(offsets), KEY_LINKS)


def body_rotations(model: mujoco.MjModel, qpos: np.ndarray, bodies: tuple[str, ...]) -> np.ndarray:
    """World rotation matrices (len(bodies), 3, 3) of ``bodies`` at configuration ``qpos``."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data.xmat[[model.body(b).id for b in bodies]].reshape(-1, 3, 3).copy()


@lru_cache(maxsize=4)
def ik_solver(cfg: IKConfig = IKConfig()) -> IKSolver:
    """The process's solver for ``cfg``, built once (model, tasks, limits) and reused clip after clip."""
    return IKSolver(cfg)


@lru_cache(maxsize=1)
def ik_kinematics() -> G1Kinematics:
    """The process's batched G1 forward kinematics (for ground alignment)."""
    return G1Kinematics()


def ik_targets(motion: HumanMotion, solver: IKSolver) -> tuple[np.ndarray, np.ndarray]:
    """Scaled keypoint positions (T, K, 3) and G1 link orientation targets (T, K, 3, 3)."""
    offset_rot = solver.rest_offsets(motion.offsets)
    pos, human_rot = scaled_keypoints(motion, solver.model)
    return pos, human_rot @ offset_rot


def flat_feet(rot: np.ndarray) -> np.ndarray:
    """Foot-link targets (..., 3, 3) turned level, keeping their heading: a planted G1 sole lies flat
    (a pitched or rolled foot would put its toe or edge into the floor)."""
    yaw = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    return Rotation.from_euler("z", yaw.reshape(-1, 1)).as_matrix().reshape(rot.shape)


@lru_cache(maxsize=4)
def ik_settings(cfg: IKConfig = IKConfig()) -> str:
    """A short key of every setting the teacher's output depends on (cached outputs and the pairs' index
    lines are keyed on it); computed once per config."""
    settings = {"config": asdict(cfg), "tasks": TASK_COSTS, "upright": REST_UPRIGHT_COST,
                "planted": [SHUFFLE_SPEED, contact.SPEED_SMOOTH_S, contact.RAMP_S]}
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]


def planted_feet(ankles: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) bool: the feet the teacher holds planted and flat, from the scaled ankles (T, 2, 3): an ankle
    within 3 cm of its lowest height and slow vertically (``metrics.foot_contact``), but for the frames
    in which it moves faster than ``SHUFFLE_SPEED`` between two slower frames of the same run. Such
    a foot shuffles low along the floor from one stance to the next: it steps, and each stance is held
    where it is (cmu_131_08's left foot moves about 80 cm in its first second within 1.5 cm of its standing
    height)."""
    low = metrics.foot_contact(ankles[..., 2] - ankles[..., 2].min(axis=0), fps)
    fast = contact.horizontal_speed(ankles, fps) > SHUFFLE_SPEED
    return low & ~contact.between(fast & low, low & ~fast, low)


def retarget_ik(motion: HumanMotion, cfg: IKConfig = IKConfig()) -> RobotMotion:
    """G1 trajectory at the motion's fps: IK on the scaled keypoints (planted feet held, see
    ``contact``), then joint limits and the per-clip ground (lowest sole point on z = 0)."""
    if motion.num_frames < 1:
        raise ValueError(f"{motion.source}: the clip has no frames")
    solver = ik_solver(cfg)
    pos, rot = ik_targets(motion, solver)
    ankles = [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")]
    planted = planted_feet(pos[:, ankles], motion.fps)
    pos[:, ankles] = plant_feet(pos[:, ankles], motion.fps, planted)
    rot[:, ankles] = np.where(planted[..., None, None], flat_feet(rot[:, ankles]), rot[:, ankles])
    qpos = np.empty((motion.num_frames, solver.model.nq))
    solver.start(pos[0, 0], rot[0, 0])
    qpos[0] = solver.solve(pos[0], rot[0], cfg.first_iters, None)
    dt = 1.0 / motion.fps
    for t in range(1, motion.num_frames):
        qpos[t] = solver.solve(pos[t], rot[t], cfg.max_iters, dt)
    robot = RobotMotion(
        fps=motion.fps, root_pos=qpos[:, :3], root_quat=qpos[:, 3:7], dof_pos=qpos[:, 7:], source=motion.source
    )
    return ground_align(clamp_to_limits(robot, solver.spec), ik_kinematics())

