"""Post-processing of a G1 clip: ground contact, joint limits, velocities, and the native arrays.

Velocities are central differences (one-sided at the two ends), in 1/s; angular velocities are world
frame, from the relative rotation between neighbouring frames (exact for a constant angular velocity).
Forward kinematics runs once per clip: ``ground_aligned_arrays`` takes the ground offset from the same
FK pass as the body poses (a vertical shift of the root shifts every body by the same amount). It can
run that pass over the frames of several clips at once; the converter calls it clip by clip, since a
batched pass rounds a frame by where it falls in the batch. On the CPU the FK is the compiled chain
of ``G1Kinematics.poses`` (at a few hundred frames torch's per-op overhead would double its time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from functools import lru_cache

import numpy as np
import torch
from numba import njit

from ikmr_cli.jit import JIT, fma_norm
from ikmr_cli.robot.fk import G1Kinematics, rotation_quadratic
from ikmr_cli.robot.flight import grounding_shift
from ikmr_cli.robot.g1 import NUM_DOF, G1Spec
from ikmr_cli.robot.motion import RobotMotion


def _fk(motion: RobotMotion, kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Body positions (T,B,3) and wxyz orientations (T,B,4) in the kinematics' dtype."""
    check_motion(motion)
    return _poses(motion.root_pos, motion.root_quat, motion.dof_pos, kin)


def _poses(root_pos: np.ndarray, root_quat: np.ndarray, dof_pos: np.ndarray,
           kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """FK as numpy arrays: on the CPU the compiled chain (``G1Kinematics.poses``: at a clip's length
    torch's per-op overhead would double the time), elsewhere torch's, copied back."""
    if kin.device.type == "cpu":
        return kin.poses(root_pos, root_quat, dof_pos)
    with torch.no_grad():
        pos, quat = kin.forward(kin.tensor(root_pos), kin.tensor(root_quat), kin.tensor(dof_pos))
    return pos.cpu().numpy(), quat.cpu().numpy()


def body_poses(motion: RobotMotion, kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T,B,3) and wxyz orientations (T,B,4) of every body, float64."""
    pos, quat = _fk(motion, kin)
    return pos.astype(np.float64), quat.astype(np.float64)


def _lowest_sole(pos: np.ndarray, quat: np.ndarray, kin: G1Kinematics) -> np.ndarray:
    """Height (T,) float64 of the lowest point of either foot's collision capsules, from FK output. Only
    the points' heights are formed, each a quadratic form in its foot's quaternion
    (``fk.rotation_quadratic``): one product of the feet's pairwise quaternion products with the
    points' height rows (BLAS), between two compiled passes (the products; each frame's lowest point)."""
    feet, height_rows, base, radius = _sole_points(kin)
    return _lowest_point(pos, base, _pair_products(quat, feet) @ height_rows, radius)


@njit(**JIT)
def _pair_products(quat: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """Per frame the pairwise products q_i q_k (i-major, float64) of the bodies ``feet``' quaternions
    (T, B, 4), foot after foot: (T, F * 16)."""
    out = np.empty((quat.shape[0], len(feet) * 16))
    for t in range(quat.shape[0]):
        for f in range(len(feet)):
            for i in range(4):
                qi = np.float64(quat[t, feet[f], i])
                for k in range(4):
                    out[t, f * 16 + i * 4 + k] = qi * np.float64(quat[t, feet[f], k])
    return out


@njit(**JIT)
def _lowest_point(pos: np.ndarray, base: np.ndarray, rise: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Per frame the lowest of the points' heights: their bodies' (``base``, K) origin heights (float64)
    plus their ``rise`` (T, K) above them, less their ``radius`` (K,)."""
    out = np.empty(pos.shape[0])
    for t in range(pos.shape[0]):
        low = np.inf
        for k in range(len(base)):
            low = min(low, np.float64(pos[t, base[k], 2]) + rise[t, k] - radius[k])
        out[t] = low
    return out


@lru_cache(maxsize=8)
def _sole_points(kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both soles' body indices (F,); for every capsule end point (K) its height above its foot's origin
    as a linear map of the foot's pairwise quaternion products (F * 16, K: zero on the other foot's),
    its foot's body index (K,) and its radius (K,) (once per model)."""
    soles = list(kin.spec.soles.values())
    feet = np.array([kin.body_index(sole.body) for sole in soles])
    foot_of = np.concatenate([np.full(len(sole.points), i) for i, sole in enumerate(soles)])
    local = torch.from_numpy(np.concatenate([sole.points for sole in soles]).astype(np.float64))
    rows = rotation_quadratic(local)[:, 2].numpy()  # (K, 16): the rotated point's height
    height_rows = np.zeros((len(feet), 16, len(foot_of)))
    height_rows[foot_of, :, np.arange(len(foot_of))] = rows
    return (feet, height_rows.reshape(-1, len(foot_of)), feet[foot_of],
            np.concatenate([sole.radius for sole in soles]))


@lru_cache(maxsize=8)
def straight_height(kin: G1Kinematics) -> float:
    """Height (m) of the pelvis over its lowest sole point, upright with every joint at zero: as high as a
    pelvis stands over a flat foot (0.79 m on the G1)."""
    upright = RobotMotion(30.0, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0, 0.0]]),
                          np.zeros((1, len(kin.spec.joint_names))))
    return float(1.0 - sole_heights(upright, kin)[0])


def sole_heights(motion: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """Height (T,) of the lowest point of either foot's collision capsules in each frame."""
    return _lowest_sole(*_fk(motion, kin), kin)


def _lower(motion: RobotMotion, dz: float | np.ndarray) -> RobotMotion:
    root_pos = motion.root_pos.astype(np.float64, copy=True)
    root_pos[:, 2] -= dz
    return replace(motion, root_pos=root_pos)


def ground_align(motion: RobotMotion, kin: G1Kinematics) -> RobotMotion:
    """Shift the root height so that the lowest sole point over the whole clip lies on z = 0."""
    return _lower(motion, float(sole_heights(motion, kin).min()))


# Per-frame grounding (``contact_band``): a frame whose lowest sole point is within this band of the
# floor (or below it) is a stance frame and is lowered or raised onto z = 0; a frame higher than that is
# in flight and keeps its height above the band, so the map from raw to grounded sole height is continuous.
CONTACT_BAND_M = 0.05


def ground_aligned_arrays(
    motions: Sequence[RobotMotion], kin: G1Kinematics, contact_band: float | None = None,
    flight: Sequence[np.ndarray] | None = None,
) -> list[tuple[RobotMotion, dict[str, np.ndarray]]]:
    """``ground_align`` and ``trajectory_arrays`` of each clip (all at one rate), from one FK pass over
    the frames of all of them; each clip is aligned on its own lowest sole point. With ``contact_band``
    (m) every frame is grounded on its own instead: its root height moves by min(lowest sole, band), so
    that stance feet rest on the floor frame by frame (a clip's single low frame cannot lift the rest of
    it off the floor) and no frame is below it. With ``flight`` as well (each clip's (T,) source flight
    frames) stance frames put their lowest sole on the floor and flights follow a ballistic arc
    (``robot.flight.grounding_shift``)."""
    if not motions:
        return []
    fps = motions[0].fps
    if any(m.fps != fps for m in motions):
        raise ValueError(f"clips aligned together must share one rate, got {sorted({m.fps for m in motions})}")
    lengths, cat, pos, quat, dz = _grounded_fk(motions, kin, contact_band, flight)
    spans = _spans(lengths)
    aligned = [_lower(m, dz[a:b]) for m, (a, b) in zip(motions, spans, strict=True)]
    whole = RobotMotion(fps, np.concatenate([m.root_pos for m in aligned]), cat["root_quat"], cat["dof_pos"])
    arrays = _native_arrays(whole, kin, kin.spec, pos, quat, lengths)
    shared = {k for k, v in arrays.items() if not v.ndim or k in _NAMES}
    return [(m, {k: v if k in shared else v[a:b] for k, v in arrays.items()} | _contacts(m))
            for m, (a, b) in zip(aligned, spans, strict=True)]


def _spans(lengths: Sequence[int]) -> list[tuple[int, int]]:
    """The [start, stop) rows of clips of ``lengths`` laid end to end."""
    stops = np.cumsum(lengths).tolist()
    return list(zip([0, *stops[:-1]], stops, strict=True))


def _contacts(motion: RobotMotion) -> dict[str, np.ndarray]:
    """The native ``contacts`` entry of a clip whose source's foot contacts are known."""
    return {} if motion.contacts is None else {"contacts": np.asarray(motion.contacts, dtype=bool)}


def _grounded_fk(motions: Sequence[RobotMotion], kin: G1Kinematics, contact_band: float | None,
                 flight: Sequence[np.ndarray] | None = None):
    """Clip lengths, the concatenated arrays, FK of all frames lowered as ``ground_aligned_arrays`` says,
    and each frame's lowering (m)."""
    for motion in motions:
        check_motion(motion)
    if flight is not None and (contact_band is None or len(flight) != len(motions)):
        raise ValueError("flight phases need the contact band and one mask per clip")
    lengths = np.array([m.num_frames for m in motions])
    cat = {k: np.concatenate([getattr(m, k) for m in motions]) for k in ("root_pos", "root_quat", "dof_pos")}
    pos, quat = _poses(cat["root_pos"], cat["root_quat"], cat["dof_pos"], kin)
    lowest = _lowest_sole(pos, quat, kin)
    if contact_band is None:
        dz = np.repeat(np.minimum.reduceat(lowest, np.cumsum(lengths) - lengths), lengths)
    else:
        dz = np.concatenate([
            grounding_shift(lowest[a:b], cat["root_pos"][a:b, 2], None if flight is None else flight[i],
                            motions[0].fps, contact_band)
            for i, (a, b) in enumerate(_spans(lengths))])
    pos[..., 2] -= dz[:, None].astype(pos.dtype)
    return lengths, cat, pos, quat, dz


def grounded_body_positions(motions: Sequence[RobotMotion], kin: G1Kinematics,
                            contact_band: float | None = None,
                            flight: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
    """Each clip's body positions (T, B, 3) as ``ground_aligned_arrays`` would write them, without the
    rest of its arrays (one FK pass)."""
    if not motions:
        return []
    lengths, _, pos, _, _ = _grounded_fk(motions, kin, contact_band, flight)
    return [pos[a:b] for a, b in _spans(lengths)]


def clamp_to_limits(motion: RobotMotion, spec: G1Spec) -> RobotMotion:
    """Clip every joint angle into its MJCF range."""
    return replace(motion, dof_pos=np.clip(motion.dof_pos, spec.lower, spec.upper))


def linear_velocity(x: np.ndarray, fps: float, lengths: Sequence[int] | None = None) -> np.ndarray:
    """Time derivative (T,…) of samples x (T,…) at ``fps``: central inside, one-sided at the ends
    (``lengths``: x holds these clips one after another; no difference crosses from one to the next).
    The differences are in x's dtype, the quotients float64 (numpy's promotion), in one compiled pass."""
    nxt, prv, span = _neighbours(lengths if lengths is not None else [len(x)], fps)
    x = np.ascontiguousarray(x)
    return _differences(x.reshape(len(x), math.prod(x.shape[1:])), nxt, prv, span).reshape(x.shape)


@njit(**JIT)
def _differences(x: np.ndarray, nxt: np.ndarray, prv: np.ndarray, span: np.ndarray) -> np.ndarray:
    """(x[nxt[t]] - x[prv[t]]) / span[t] per row of x (T, C): the difference in x's dtype, the quotient
    float64."""
    out = np.empty(x.shape)
    for t in range(x.shape[0]):
        a, b, s = nxt[t], prv[t], span[t]
        for c in range(x.shape[1]):
            out[t, c] = (x[a, c] - x[b, c]) / s
    return out


def angular_velocity(quat: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T,…,3) of wxyz orientations (T,…,4), same stencil as
    ``linear_velocity``: rotation vector of q[t+1] q[t-1]^-1 over the time between them."""
    return _angular_velocity(np.asarray(quat, dtype=np.float64), fps)


def _angular_velocity(quat: np.ndarray, fps: float, lengths: Sequence[int] | None = None) -> np.ndarray:
    """``angular_velocity`` in the quaternions' float dtype (the relative rotation is standardised to
    w >= 0, so the rotation vector is the short way round); ``lengths`` as in ``linear_velocity``.

    What ``pytorch_kinematics.transforms`` gives (``quaternion_multiply(unit[nxt],
    quaternion_invert(unit[prv]))``, then ``quaternion_to_axis_angle``) bit for bit, in two compiled
    passes (numba; torch's per-op overhead and strided copies were most of a clip's velocities) around
    torch's sine of the half angles: the same operations in the same order, torch's norms' fused
    multiply-adds, the C library's arc tangent as torch's strided one."""
    nxt, prv, span = _neighbours(lengths if lengths is not None else [len(quat)], fps)
    quat = np.ascontiguousarray(quat)
    rel, half = _relative_turns(quat.reshape(len(quat), -1, 4), nxt, prv)
    with torch.no_grad():
        sin = torch.sin(torch.from_numpy(half)).numpy()
    consts = np.array([0.5, 48.0, 1e-6], dtype=quat.dtype)  # torch's Python scalars, in the tensor's dtype
    return _rotation_vectors(rel, half, sin, span.astype(quat.dtype), consts).reshape(*quat.shape[:-1], 3)


@njit(**JIT)
def _relative_turns(quat: np.ndarray, nxt: np.ndarray, prv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit q[nxt[t]] times the inverse of unit q[prv[t]], standardised to w >= 0, of quaternions (T, B, 4)
    in their dtype, and its half angle (T * B,): atan2 of the vector part's norm and w. Each quaternion is
    made unit once (it is the next of one frame and the previous of another)."""
    unit = np.empty_like(quat)
    for t in range(quat.shape[0]):
        for k in range(quat.shape[1]):
            w, x, y, z = quat[t, k, 0], quat[t, k, 1], quat[t, k, 2], quat[t, k, 3]
            norm = math.sqrt(w * w + x * x + y * y + z * z)
            unit[t, k, 0], unit[t, k, 1], unit[t, k, 2], unit[t, k, 3] = w / norm, x / norm, y / norm, z / norm
    out = np.empty_like(quat)
    half = np.empty(quat.shape[0] * quat.shape[1], quat.dtype)
    for t in range(quat.shape[0]):
        a, b = nxt[t], prv[t]
        for k in range(quat.shape[1]):
            aw, ax, ay, az = unit[a, k, 0], unit[a, k, 1], unit[a, k, 2], unit[a, k, 3]
            bw, bx, by, bz = unit[b, k, 0], -unit[b, k, 1], -unit[b, k, 2], -unit[b, k, 3]
            ow = aw * bw - ax * bx - ay * by - az * bz
            ox = aw * bx + ax * bw + ay * bz - az * by
            oy = aw * by - ax * bz + ay * bw + az * bx
            oz = aw * bz + ax * by - ay * bx + az * bw
            if ow < 0:
                ow, ox, oy, oz = -ow, -ox, -oy, -oz
            out[t, k, 0], out[t, k, 1], out[t, k, 2], out[t, k, 3] = ow, ox, oy, oz
            half[t * quat.shape[1] + k] = math.atan2(fma_norm(ox, oy, oz), ow)
    return out, half


@njit(**JIT)
def _rotation_vectors(rel: np.ndarray, half: np.ndarray, sin: np.ndarray, span: np.ndarray, consts: np.ndarray
                      ) -> np.ndarray:
    """Rotation vectors over ``span`` (T,) of relative rotations (T, B, 4) from their half angles and
    the sines of those (T * B,): the vector part over sin(angle / 2) / angle (its series
    ``consts[0] - angle^2 / consts[1]`` under ``consts[2]``)."""
    out = np.empty((rel.shape[0], rel.shape[1], 3), rel.dtype)
    for t in range(rel.shape[0]):
        for k in range(rel.shape[1]):
            i = t * rel.shape[1] + k
            angle = half[i] + half[i]
            s = consts[0] - (angle * angle) / consts[1] if abs(angle) < consts[2] else sin[i] / angle
            for c in range(3):
                out[t, k, c] = rel[t, k, c + 1] / s / span[t]
    return out


def trajectory_arrays(
    motion: RobotMotion, kin: G1Kinematics, spec: G1Spec | None = None
) -> dict[str, np.ndarray]:
    """Every array of the native trajectory NPZ (DESIGN.md), plus body_lin_vel_w / body_ang_vel_w:
    float32 trajectories, float64 ``fps``, unicode name arrays."""
    pos, quat = _fk(motion, kin)
    return _native_arrays(motion, kin, spec if spec is not None else kin.spec, pos, quat, [motion.num_frames]) | _contacts(motion)


_NAMES = ("joint_names", "body_names")


def _native_arrays(
    motion: RobotMotion, kin: G1Kinematics, spec: G1Spec, body_pos: np.ndarray, body_quat: np.ndarray,
    lengths: Sequence[int],
) -> dict[str, np.ndarray]:
    """``trajectory_arrays`` from FK output, of clips of ``lengths`` frames one after another in
    ``motion`` (body velocities in the FK dtype; the root's are the pelvis body's, the first body)."""
    body_ang_vel = _angular_velocity(body_quat, motion.fps, lengths)
    body_lin_vel = linear_velocity(body_pos, motion.fps, lengths)
    arrays = {
        "dof_pos": motion.dof_pos,
        "dof_vel": linear_velocity(motion.dof_pos, motion.fps, lengths),
        "root_pos": motion.root_pos,
        "root_quat": motion.root_quat,
        "root_lin_vel": body_lin_vel[:, 0],
        "root_ang_vel": body_ang_vel[:, 0],
        "body_pos_w": body_pos,
        "body_quat_w": body_quat,
        "body_lin_vel_w": body_lin_vel,
        "body_ang_vel_w": body_ang_vel,
    }
    return {
        "fps": np.array(motion.fps, dtype=np.float64),
        "joint_names": np.array(spec.joint_names, dtype=np.str_),
        "body_names": np.array(kin.body_names, dtype=np.str_),
        **{k: np.ascontiguousarray(v, dtype=np.float32) for k, v in arrays.items()},
    }


def check_motion(motion: RobotMotion) -> None:
    """Raise ValueError unless the clip's arrays have consistent shapes, finite values and fps > 0."""
    t = motion.dof_pos.shape[0] if motion.dof_pos.ndim == 2 else -1
    shapes = {"dof_pos": (t, NUM_DOF), "root_pos": (t, 3), "root_quat": (t, 4)}
    for name, shape in shapes.items():
        arr = getattr(motion, name)
        if arr.shape != shape or t < 1:
            raise ValueError(
                f"{motion.source or 'motion'}: {name} has shape {arr.shape}, expected (T, {shape[1]})"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"{motion.source or 'motion'}: {name} holds NaN or Inf")
    if motion.contacts is not None and np.shape(motion.contacts) != (t, 2):
        raise ValueError(f"{motion.source or 'motion'}: contacts has shape {np.shape(motion.contacts)}, expected (T, 2)")
    if not (np.isfinite(motion.fps) and motion.fps > 0):
        raise ValueError(f"{motion.source or 'motion'}: fps {motion.fps} is not positive")


def _neighbours(lengths: Sequence[int], fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices after/before each frame of clips of ``lengths`` frames laid end to end, and the time
    between them (central, one-sided at each clip's ends; a single frame gets zero velocity)."""
    lengths = np.asarray(lengths)
    first = np.repeat(np.cumsum(lengths) - lengths, lengths)
    last = first + np.repeat(lengths - 1, lengths)
    idx = np.arange(len(first))
    nxt, prv = np.minimum(idx + 1, last), np.maximum(idx - 1, first)
    span = np.maximum(nxt - prv, 1) / fps
    return nxt, prv, span
