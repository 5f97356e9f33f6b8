"""Feature arrays the network reads and writes, and the decode of robot features back to a RobotMotion.

Human features (T, 137) per frame come from joint world positions only (``human/canonical.py``), so
that every source encoding of the same motion (AMASS rotations, BVH or ASF rigs with their own rest
poses and bone axes, twists, units) gives the same features. For each of the 21 non-root SMPL joints:
its position relative to the pelvis in the heading frame, divided by the leg length (3), and the unit
direction of its bone in the pelvis frame (3). The pelvis joint's six channels hold the pelvis frame's
pitch/roll in the heading frame (6D; the frame is built from the hip and spine positions). Then the
root height above the source floor (the clip's standing-ankle line) and the root linear velocity in
the heading frame, both divided by the leg length, and the yaw rate. A body of any size and any
length unit therefore gives the same features. Robot features (T, 40): the 29 joint angles
normalised by their limits to [-1, 1], root height, root orientation in the heading frame (6D), root
velocity in the heading frame (3), yaw rate. The root goes through the network as rates, so that noise
on the source root is filtered by it rather than copied; ``decode_robot`` integrates the rates over the
whole clip and anchors the result to the scaled source root with a complementary filter (low
frequencies from the source, high frequencies from the network) so that it cannot drift.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np
from numba import njit
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from ikmr_cli.errors import InputError
from ikmr_cli.human import canonical, clavicle
from ikmr_cli.human.motion import NUM_JOINTS, HumanMotion
from ikmr_cli.jit import JIT, fma, fma_norm
from ikmr_cli.robot import g1
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.teacher.scaling import FLOOR_BAND, KEY_JOINTS, compute_scaling, source_floor

MODEL_FPS = 30.0
# The decode's anchor to the scaled source root (``_anchor``): motion slower than about this follows the
# source, faster motion is the network's. Measured on held-out real clips (v2 at 4k steps): tau 1 s with
# a first-order filter left the pelvis 7 cm off the teacher's (key bodies 8.4 cm mean); 0.5 s second
# order: 5.8 cm, and key-joint error under 5 cm root noise 3.0 -> 2.3 cm (MKJA 11.8 -> 15.7 m/s^2, the
# teacher's 149); 0.15 s: 5.6 cm but 3.3 cm and 39 m/s^2.
ANCHOR_TAU_S = 0.5
ANCHOR_DAMPING = 1.0
# D_B upsamples time with transposed convolutions, which leave a ripple at the frame rate's Nyquist
# frequency (a checkerboard: 65 % of second differences flip sign on held-out clips, tripling jerk). A
# fixed zero-phase Gaussian low-pass of this std (frames) on the stitched output removes it (gain 1e-5
# at 15 Hz, 0.64 at 3 Hz, at 30 fps); 0 turns it off. At 1.0 frame (gain 0.007 at 15 Hz) enough ripple
# was left to make the network's feet slide (60 cm/s in stance on ten held-out clips, 44 at 1.5) and the
# refinement's last, unsmoothed step carry it into the joints (jerk 0.94x the teacher's, 0.44x at 1.5);
# key bodies moved by less than 0.1 cm (the refinement restores what the low-pass takes: robot/refine.py).
DECODE_SMOOTH_FRAMES = 1.5
NUM_DOF = g1.NUM_DOF

# The human features a checkpoint was trained on (its card says which; ``human_inputs`` computes both).
POSITIONS = "positions-v2"  # from joint positions: every checkpoint trained since December 2026
ROTATIONS = "rotations-v1"  # the source's local rotations: models/ikmr_g1_v1, kept for comparison
FEATURE_KINDS = (POSITIONS, ROTATIONS)

# Human feature layout: six channels per SMPL joint, then the root's motion.
H_ROT = slice(0, 6 * NUM_JOINTS)
H_HEIGHT = 6 * NUM_JOINTS
H_VEL = slice(H_HEIGHT + 1, H_HEIGHT + 4)
H_YAW_RATE = H_HEIGHT + 4
HUMAN_DIM = H_YAW_RATE + 1
# Robot feature layout.
R_DOF = slice(0, NUM_DOF)
R_HEIGHT = NUM_DOF
R_ROT = slice(R_HEIGHT + 1, R_HEIGHT + 7)
R_VEL = slice(R_HEIGHT + 7, R_HEIGHT + 10)
R_YAW_RATE = R_HEIGHT + 10
ROBOT_DIM = R_YAW_RATE + 1

# The body axis that points forward: SMPL's body frame faces +z, the G1's pelvis faces +x.
HUMAN_FORWARD_AXIS = 2
ROBOT_FORWARD_AXIS = 0


@dataclass(frozen=True)
class FeatureNorm:
    """Per-channel mean/std of the training features; the robot joint channels keep (0, 1) because
    they are already limit-normalised and the decoder's tanh must map onto exactly that range."""

    mean_a: np.ndarray  # (HUMAN_DIM,)
    std_a: np.ndarray
    mean_b: np.ndarray  # (ROBOT_DIM,)
    std_b: np.ndarray

    @classmethod
    def fit(cls, human: list[np.ndarray], robot: list[np.ndarray], floor: float = 1e-2) -> FeatureNorm:
        xa, yb = np.concatenate(human), np.concatenate(robot)
        mean_b, std_b = yb.mean(0), np.maximum(yb.std(0), floor)
        mean_b[R_DOF], std_b[R_DOF] = 0.0, 1.0
        return cls(xa.mean(0), np.maximum(xa.std(0), floor), mean_b, std_b)

    @classmethod
    def identity(cls) -> FeatureNorm:
        return cls(np.zeros(HUMAN_DIM), np.ones(HUMAN_DIM), np.zeros(ROBOT_DIM), np.ones(ROBOT_DIM))

    def to_dict(self) -> dict[str, list[float]]:
        return {k: np.asarray(getattr(self, k), dtype=np.float64).tolist() for k in ("mean_a", "std_a", "mean_b", "std_b")}

    @classmethod
    def from_dict(cls, d: dict[str, list[float]]) -> FeatureNorm:
        return cls(*(np.asarray(d[k], dtype=np.float64) for k in ("mean_a", "std_a", "mean_b", "std_b")))


@dataclass
class PairClip:
    """One paired clip (human and robot) as features at the model rate: what training and the latent analysis read."""

    id: str
    kind: str
    xa: np.ndarray  # (T, HUMAN_DIM)
    yb: np.ndarray  # (T, ROBOT_DIM)
    sa: np.ndarray  # (22, 3)
    xa_noisy: np.ndarray | None = None  # (K, T, HUMAN_DIM): xa with Gaussian noise on the source root

    @property
    def frames(self) -> int:
        return len(self.xa)


def _rot6d(mat: np.ndarray) -> np.ndarray:
    """``tf.matrix_to_rotation_6d`` of matrices (..., 3, 3) on the array itself: their first two rows,
    copied (no tensor round trip for a slice)."""
    return np.ascontiguousarray(mat[..., :2, :]).reshape(*mat.shape[:-2], 6)


def _from_rot6d(d6: np.ndarray) -> np.ndarray:
    """``tf.rotation_6d_to_matrix`` of 6D rotations (T, 6) as float64 matrices (T, 3, 3), bit for bit
    (``_gram_schmidt``)."""
    return _gram_schmidt(np.asarray(d6, dtype=np.float64), 1e-12)


@njit(**JIT)
def _gram_schmidt(d6: np.ndarray, eps: float) -> np.ndarray:
    """Rows (b1, b2, b1 x b2) of each 6D rotation (a1, a2): b1 = a1 / |a1|, b2 = the part of a2 normal to
    b1, normalised (norms floored at ``eps``), compiled with torch's operations in torch's order
    (``F.normalize``'s norm and torch.cross fuse their multiply-adds; the dot product is a sum of
    rounded products), on a clip's few hundred rows without its per-op overhead."""
    out = np.empty((d6.shape[0], 3, 3))
    for t in range(d6.shape[0]):
        x0, x1, x2, y0, y1, y2 = d6[t, 0], d6[t, 1], d6[t, 2], d6[t, 3], d6[t, 4], d6[t, 5]
        n = fma_norm(x0, x1, x2)
        n = eps if n < eps else n
        x0, x1, x2 = x0 / n, x1 / n, x2 / n
        dot = 0.0 + x0 * y0 + x1 * y1 + x2 * y2  # torch's sum starts from +0 (the sign of a zero dot)
        y0, y1, y2 = y0 - dot * x0, y1 - dot * x1, y2 - dot * x2
        n = fma_norm(y0, y1, y2)
        n = eps if n < eps else n
        y0, y1, y2 = y0 / n, y1 / n, y2 / n
        out[t, 0, 0], out[t, 0, 1], out[t, 0, 2] = x0, x1, x2
        out[t, 1, 0], out[t, 1, 1], out[t, 1, 2] = y0, y1, y2
        out[t, 2, 0] = fma(x1, y2, -(x2 * y1))
        out[t, 2, 1] = fma(x2, y0, -(x0 * y2))
        out[t, 2, 2] = fma(x0, y1, -(x1 * y0))
    return out


def heading_yaw(rot: np.ndarray, forward_axis: int) -> np.ndarray:
    """Unwrapped yaw (T,) of a body's forward axis projected on the ground plane."""
    fwd = rot[:, :, forward_axis]
    return np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))


def _rates(x: np.ndarray, fps: float) -> np.ndarray:
    """Forward differences times fps, the last one repeated, so that x[t+1] = x[t] + rate[t] / fps."""
    if len(x) < 2:
        return np.zeros_like(x)
    d = np.diff(x, axis=0) * fps
    return np.concatenate([d, d[-1:]], axis=0)


def _root_features(root_pos: np.ndarray, root_rot: np.ndarray, forward_axis: int, fps: float,
                   heading: tuple[np.ndarray, np.ndarray] | None = None):
    """(height (T,), pitch/roll rotation in the heading frame (T,3,3), heading velocity (T,3), yaw rate (T,));
    ``heading``: the root's ``_heading`` when the caller has it."""
    yaw, heading_inv = _heading(root_rot, forward_axis) if heading is None else heading
    tilt = heading_inv @ root_rot
    vel = (heading_inv @ _rates(root_pos, fps)[..., None])[..., 0]
    return root_pos[:, 2], tilt, vel, _rates(yaw, fps)


def _heading(rot: np.ndarray, forward_axis: int) -> tuple[np.ndarray, np.ndarray]:
    """The unwrapped heading yaw (T,) of rotations (T,3,3) and the rotations about z that undo it."""
    yaw = heading_yaw(rot, forward_axis)
    return yaw, _yaw_matrix(-yaw)


def _yaw_matrix(yaw: np.ndarray) -> np.ndarray:
    """Rotations (T,3,3) about the world z axis by ``yaw`` (T,) rad (matrices: composing them with
    other matrices is one batched product, no quaternion round trip)."""
    return Rotation.from_euler("z", np.asarray(yaw)[:, None]).as_matrix()


def _check_rate(fps: float) -> None:
    if abs(fps - MODEL_FPS) > 1e-6:
        raise ValueError(f"features need the model rate {MODEL_FPS:g} fps, got {fps:g} fps: resample first")


def features_from_positions(pos: np.ndarray, offsets: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, HUMAN_DIM) float32 features and the pelvis frame's unwrapped heading yaw (T,) (``heading_yaw``)
    of joint world positions (T, 22, 3) at the model rate; ``offsets`` (22, 3) only give the leg length
    (bone lengths). Collar bones outside the range a body holds them are held to it first
    (``clavicle.held_clavicles``)."""
    _check_rate(fps)
    pos = clavicle.held_clavicles(np.asarray(pos, dtype=np.float64))
    t = len(pos)
    unit = canonical.leg_length(offsets)
    if not unit > 1e-6:
        raise ValueError("the skeleton has no leg length (hip, knee and ankle bones of zero length)")
    pelvis = canonical.pelvis_frame(pos)
    heading = _heading(pelvis, HUMAN_FORWARD_AXIS)
    height, tilt, vel, yaw_rate = _root_features(pos[:, 0], pelvis, HUMAN_FORWARD_AXIS, fps, heading)
    out = np.empty((t, HUMAN_DIM))
    out[:, :6] = _rot6d(tilt)
    _joint_channels(pos, heading[1], pelvis, unit, canonical.PARENTS, out)
    # the floor fit's band is in leg lengths here, so that the length unit cannot change which windows count
    floor = source_floor(pos[:, KEY_JOINTS] / unit, fps, band=FLOOR_BAND / canonical.MEAN_LEG_M)
    out[:, H_HEIGHT] = height / unit - floor
    out[:, H_VEL], out[:, H_YAW_RATE] = vel / unit, yaw_rate
    return out.astype(np.float32), heading[0]


@njit(**JIT)
def _joint_channels(pos: np.ndarray, heading_inv: np.ndarray, pelvis: np.ndarray, unit: float,
                    parents: np.ndarray, out: np.ndarray) -> None:
    """Each non-root joint's six channels into ``out`` (T, HUMAN_DIM) columns 6 j to 6 j + 6: its position
    relative to the pelvis in the heading frame over ``unit``, ``(pos_j - pos_0) @ heading_inv^T / unit``,
    and its bone's direction in the pelvis frame, ``canonical.bone_directions(pos) @ pelvis``; compiled
    as numpy computes them (the bone's length as ``canonical.norm``, the (21, 3) @ (3, 3) products as
    OpenBLAS's, one fused multiply-add a term after the first), without their many temporaries."""
    for t in range(pos.shape[0]):
        for j in range(1, pos.shape[1]):
            d0, d1, d2 = pos[t, j, 0] - pos[t, 0, 0], pos[t, j, 1] - pos[t, 0, 1], pos[t, j, 2] - pos[t, 0, 2]
            p = parents[j]
            b0, b1, b2 = pos[t, j, 0] - pos[t, p, 0], pos[t, j, 1] - pos[t, p, 1], pos[t, j, 2] - pos[t, p, 2]
            length = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            if length > 1e-6:
                b0, b1, b2 = b0 / length, b1 / length, b2 / length
            else:
                b0, b1, b2 = 0.0, 0.0, 0.0
            for c in range(3):
                h = heading_inv[t, c]
                out[t, 6 * j + c] = fma(d2, h[2], fma(d1, h[1], d0 * h[0])) / unit
                out[t, 6 * j + 3 + c] = fma(b2, pelvis[t, 2, c], fma(b1, pelvis[t, 1, c], b0 * pelvis[t, 0, c]))


def human_inputs(motion: HumanMotion, kind: str = POSITIONS, pos: np.ndarray | None = None
                 ) -> tuple[HumanRoot, np.ndarray]:
    """What the network and the decode need of a clip at the model rate: its root track (with the
    pelvis frame from positions and the canonical skeleton S_A) and its features (T, HUMAN_DIM).
    ``kind`` ROTATIONS gives the inputs of checkpoints trained on rotation features instead; ``pos``:
    the clip's joint positions (``canonical.joint_positions``) when the caller has them already."""
    if kind == ROTATIONS:
        return _rotation_inputs(motion)
    if kind != POSITIONS:
        raise InputError(f"unknown human feature kind {kind!r} (this ikmr has {', '.join(FEATURE_KINDS)})")
    pos = canonical.joint_positions(motion) if pos is None else pos
    xa, heading = features_from_positions(pos, motion.offsets, motion.fps)
    offsets = canonical.canonical_offsets(motion.offsets)
    root = HumanRoot(np.asarray(motion.root_pos, dtype=np.float64), heading, offsets, skeleton_input(offsets),
                     motion.source)
    return root, xa


def skeleton_input(offsets: np.ndarray) -> np.ndarray:
    """S_A (22, 3) float32: a skeleton's offsets scaled to the mean SMPL leg length, so that, like every
    other input, it does not depend on the body's size or the length unit (a clip in centimetres
    otherwise gave the network offsets 100x anything it had seen)."""
    return (np.asarray(offsets, dtype=np.float64) * (canonical.MEAN_LEG_M / canonical.leg_length(offsets))).astype(
        np.float32)


def _rotation_inputs(motion: HumanMotion) -> tuple[HumanRoot, np.ndarray]:
    """The rotation features of ``ROTATIONS`` checkpoints: each joint's local rotation (6D), the root's
    as pitch/roll in the heading frame, root height and heading-frame velocity in metres, yaw rate."""
    _check_rate(motion.fps)
    t = motion.num_frames
    rot = Rotation.from_quat(motion.quats.reshape(-1, 4), scalar_first=True).as_matrix().reshape(t, NUM_JOINTS, 3, 3)
    heading = heading_yaw(rot[:, 0], HUMAN_FORWARD_AXIS)
    height, tilt, vel, yaw_rate = _root_features(motion.root_pos, rot[:, 0], HUMAN_FORWARD_AXIS, motion.fps)
    rot[:, 0] = tilt
    out = np.empty((t, HUMAN_DIM))
    out[:, H_ROT] = _rot6d(rot).reshape(t, -1)
    out[:, H_HEIGHT], out[:, H_VEL], out[:, H_YAW_RATE] = height, vel, yaw_rate
    offsets = np.asarray(motion.offsets, dtype=np.float32)
    root = HumanRoot(np.asarray(motion.root_pos, dtype=np.float64), heading, offsets, offsets, motion.source)
    return root, out.astype(np.float32)


def human_features(motion: HumanMotion, kind: str = POSITIONS) -> np.ndarray:
    """(T, HUMAN_DIM) float32 features of a clip already at the model rate."""
    return human_inputs(motion, kind)[1]


def robot_features(motion: RobotMotion, spec: g1.G1Spec) -> np.ndarray:
    """(T, ROBOT_DIM) float32 features of a G1 clip at the model rate (joints clipped into their limits)."""
    _check_rate(motion.fps)
    rot = Rotation.from_quat(motion.root_quat, scalar_first=True).as_matrix()
    height, tilt, vel, yaw_rate = _root_features(motion.root_pos, rot, ROBOT_FORWARD_AXIS, motion.fps)
    out = np.empty((motion.num_frames, ROBOT_DIM))
    out[:, R_DOF] = np.clip(2.0 * (motion.dof_pos - spec.lower) / (spec.upper - spec.lower) - 1.0, -1.0, 1.0)
    out[:, R_HEIGHT], out[:, R_ROT], out[:, R_VEL], out[:, R_YAW_RATE] = height, _rot6d(tilt), vel, yaw_rate
    return out.astype(np.float32)


@cache
def _g1_model() -> mujoco.MjModel:
    return g1.load_mj_model(scene=False)


def root_scale(offsets: np.ndarray) -> float:
    """G1 / human leg-length ratio, the teacher's root scaling, so the anchor agrees with the targets."""
    return _root_scale(np.asarray(offsets, dtype=np.float64).tobytes())


@cache
def _root_scale(offsets: bytes) -> float:  # one skeleton per dataset subject: computed once each
    return compute_scaling(np.frombuffer(offsets).reshape(-1, 3).copy(), _g1_model()).leg_ratio


def _anchor(increments: np.ndarray, source: np.ndarray, fps: float) -> np.ndarray:
    """Second-order complementary filter: the integrated increments pulled onto the source by
    x[t+1] = x[t] + inc[t] + k1 e[t] + c[t], c[t+1] = c[t] + k2 e[t], e = src - x, x[0] = src[0]
    (k1 = 2 zeta w dt, k2 = (w dt)^2, w = 1 / ANCHOR_TAU_S, zeta = ANCHOR_DAMPING).

    The source passes through a low-pass of bandwidth w, the increments through the complementary
    high-pass; the integral state c makes a constant bias of the increments (a network velocity a few
    per cent off) cost no lasting offset, where a first-order filter kept bias x tau (7 cm on held-out
    walks). One linear recursion over the clip (two scipy lfilter passes on deviations from src[0]).
    """
    if len(source) < 2:
        return source.copy()
    dt = 1.0 / fps
    k1, k2 = 2.0 * ANCHOR_DAMPING * dt / ANCHOR_TAU_S, (dt / ANCHOR_TAU_S) ** 2
    den = [1.0, k1 - 2.0, 1.0 - k1 + k2]
    dev = source - source[:1]
    return source[:1] + lfilter([0.0, 1.0, -1.0], den, increments, axis=0) + lfilter([0.0, k1, k2 - k1], den, dev, axis=0)


@dataclass(frozen=True)
class HumanRoot:
    """What the decode takes from the human clip: its root track, the heading of the pelvis frame built
    from joint positions (``canonical.pelvis_frame``), the canonical skeleton (S_A, whose leg length
    scales the root) and its name; a small record, sent between the converter's processes instead of
    the clip. Build it with ``human_inputs``."""

    root_pos: np.ndarray  # (T, 3)
    heading: np.ndarray  # (T,) the pelvis's unwrapped heading yaw (rad, ``heading_yaw``)
    offsets: np.ndarray  # (22, 3) canonical, metres: the leg length scales the root
    static: np.ndarray  # (22, 3) the network's skeleton input S_A (``skeleton_input``)
    source: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])


def decode_robot(yb: np.ndarray, human: HumanRoot, spec: g1.G1Spec, fps: float = MODEL_FPS,
                 smooth: float = DECODE_SMOOTH_FRAMES) -> RobotMotion:
    """Robot features (T, ROBOT_DIM) of a whole stitched clip -> RobotMotion.

    The features are first low-passed over time (``smooth`` frames, see ``DECODE_SMOOTH_FRAMES``).
    Yaw rate and heading-frame velocity are integrated from the scaled source root's start and kept on
    the scaled source root trajectory by the complementary filter of ``_anchor`` (horizontal position
    and heading; the height is the network's). Joint channels are mapped from [-1, 1] onto the limits.
    """
    yb = np.asarray(yb, dtype=np.float64)
    if yb.ndim != 2 or yb.shape[1] != ROBOT_DIM or len(yb) != human.num_frames:
        raise ValueError(f"robot features must be ({human.num_frames}, {ROBOT_DIM}), got {yb.shape}")
    _check_rate(fps)
    if smooth > 0:
        yb = gaussian_filter1d(yb, smooth, axis=0, mode="nearest")
    src_pos = human.root_pos * root_scale(human.offsets)
    yaw = _anchor(yb[:, R_YAW_RATE] / fps, human.heading, fps)
    root_pos = np.empty_like(src_pos)
    root_pos[:, :2] = _anchor((_yaw_matrix(yaw) @ yb[:, R_VEL, None])[:, :2, 0] / fps, src_pos[:, :2], fps)
    root_pos[:, 2] = yb[:, R_HEIGHT]
    tilt = _from_rot6d(yb[:, R_ROT])  # the network's heading-frame orientation: any residual yaw is dropped
    root_rot = _yaw_matrix(yaw - heading_yaw(tilt, ROBOT_FORWARD_AXIS)) @ tilt
    dof = np.clip(spec.lower + 0.5 * (yb[:, R_DOF] + 1.0) * (spec.upper - spec.lower), spec.lower, spec.upper)
    # root_rot is a rotation by construction (a yaw rotation times a Gram-Schmidt frame): scipy's checks
    # and orthogonalisation of arbitrary matrices (most of the decode's time) have nothing to do
    quat = Rotation.from_matrix(root_rot, assume_valid=True).as_quat(scalar_first=True)
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    return RobotMotion(fps=fps, root_pos=root_pos, root_quat=quat, dof_pos=dof, source=human.source)
