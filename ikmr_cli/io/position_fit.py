"""Joint positions on the SMPL 22-joint topology as a :class:`HumanMotion`: the joints a keypoint set lacks
placed from the ones it has, one skeleton per clip, and the rotations that pose that skeleton.

Positions carry no rotations; what the rest of the pipeline needs is derived from them, never invented:

- A missing joint is held where the mean SMPL rest skeleton has it, in a frame built from the joints
  around it: a spine joint (spine1, spine3 where Human3.6M lacks them) on the spine between the nearest
  joints below and above it, turned by the hip and shoulder lines; a collar between spine3 and its
  shoulder; a toe in front of its ankle, its heading the knee's hinge axis (the pelvis's left where the
  leg is straight), the sole level near the floor and the foot at its rest angle to the shank once the
  ankle is well off it (a foot in the air points along the leg). Lengths scale with the clip's own
  (median) lengths.
- The skeleton: each bone's median length over the clip along the mean SMPL bone direction, so the
  per-frame length noise of a video lifter neither changes the network's skeleton input nor reaches
  the joint positions the pipeline reads (they are the forward kinematics of this skeleton).
- Rotations: each joint's global rotation turns its rest bone onto the measured one; the twist about
  the bone comes from a second direction: the hip line (pelvis, spine), the collar line (chest, neck),
  the torso's up (collars) and, for a leg or an arm, the hinge axis of its knee or elbow (normal to the
  bent limb's plane), so that the knee and elbow turn as hinges. A straight limb has no plane: its axis
  is then the parent's rest axis carried along the bone. A foot's roll follows its knee's axis; a chain
  end without a child (head, toes, wrists without hands) turns with its parent.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numba import njit
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from ikmr_cli.human.canonical import dot, mean_offsets, norm, offsets_at_lengths, orthonormal_frame, unit
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_PARENTS, SMPL_REST_TO_WORLD
from ikmr_cli.human.skeleton import rest_joints
from ikmr_cli.io.naming import JOINT_INDEX
from ikmr_cli.io.rest_alignment import shortest_rotations
from ikmr_cli.jit import JIT

_J = JOINT_INDEX
PARENTS = np.asarray(SMPL_PARENTS)
R0 = SMPL_REST_TO_WORLD.as_matrix()
UP = np.array([0.0, 0.0, 1.0])
SPINE = tuple(_J[n] for n in ("pelvis", "spine1", "spine2", "spine3", "neck", "head"))
STRAIGHT_SIN = np.sin(np.radians(20.0))  # a limb bent less than this uses its carried axis (blended in)
SIDES = ("left", "right")
# A derived toe: the sole level while the ankle is within FOOT_LEVEL_M of its floor line (its height
# over the clip's lowest GROUND_QUANTILE of frames), the foot at its rest angle to the shank once the
# ankle is FOOT_FREE_M higher still, blended in between.
GROUND_QUANTILE = 0.05
FOOT_LEVEL_M = 0.05
FOOT_FREE_M = 0.10
# The hands' rest offsets from the wrists (SMPL body frame, m; SMPL-24's left_hand and right_hand joints of
# the mean neutral shape): the direction a wrist's rotation turns onto the measured wrist-to-hand bone.
HAND_OFFSETS = np.array([[0.084, -0.0082, -0.0149], [-0.0846, -0.0061, -0.0103]])


@cache
def rest_world() -> np.ndarray:
    """The mean neutral SMPL rest joints (22, 3) in the world (z up, facing +x), pelvis at the origin."""
    joints = rest_joints(np.array(mean_offsets()))
    out = (joints - joints[0]) @ R0.T
    out.flags.writeable = False
    return out


def _lengths(pos: np.ndarray) -> np.ndarray:
    """Per-frame bone lengths (T, 22) (entry 0: 0)."""
    out = np.zeros(pos.shape[:2])
    out[:, 1:] = np.linalg.norm(pos[:, 1:] - pos[:, PARENTS[1:]], axis=-1)
    return out


def frame_median(x: np.ndarray) -> np.ndarray:
    """``np.median(x, axis=0)`` of (T, N): the median over the frames, taken along the rows of the
    transpose (the same values, twice as fast as partitioning down the columns)."""
    return np.median(x.T, axis=1)


def _attach(anchor: np.ndarray, primary: np.ndarray, secondary: np.ndarray, rest: tuple[np.ndarray, np.ndarray,
            np.ndarray, np.ndarray], scale: float) -> np.ndarray:
    """A point held at its rest place in the frame (primary, secondary) about ``anchor``, lengths times
    ``scale``; ``rest`` is (point, anchor, primary, secondary) of the rest skeleton."""
    point, r_anchor, r_primary, r_secondary = rest
    local = orthonormal_frame(r_primary, r_secondary).T @ (point - r_anchor)
    return anchor + scale * (orthonormal_frame(primary, secondary) @ local)


def _leg_scale(pos: np.ndarray) -> float:
    """The clip's median hip-to-ankle length along the bones over the mean SMPL skeleton's."""
    lengths, rest = frame_median(_lengths(pos)), _lengths(rest_world()[None])[0]
    legs = [(_J[f"{s}_knee"], _J[f"{s}_ankle"]) for s in SIDES]
    return float(sum(lengths[a] + lengths[b] for a, b in legs) / sum(rest[a] + rest[b] for a, b in legs))


def _hinge(upper: np.ndarray, lower: np.ndarray, carried: np.ndarray) -> np.ndarray:
    """A limb's hinge axis (T, 3): normal to the plane of its two bones, on the side of ``carried`` (the
    axis it would have unbent), blended into ``carried`` where the limb is nearly straight."""
    normal = np.cross(upper, lower)
    sin = norm(normal) / np.maximum(norm(upper) * norm(lower), 1e-12)
    normal = unit(normal)
    normal *= np.where(dot(normal, carried) < 0, -1.0, 1.0)
    weight = np.clip(sin / STRAIGHT_SIN, 0.0, 1.0)
    return unit(weight * normal + (1.0 - weight) * carried)


def _lines(pos: np.ndarray, part: str) -> np.ndarray:
    """The unit line (..., 3) from the right ``part`` (hip, shoulder, collar) to the left one."""
    return unit(pos[..., _J[f"left_{part}"], :] - pos[..., _J[f"right_{part}"], :])


def complete_joints(pos: np.ndarray, present: np.ndarray) -> np.ndarray:
    """World positions (T, 22, 3) with every joint not ``present`` placed from the others (module doc):
    needs the pelvis, hips, knees, ankles, shoulders, elbows, wrists and one joint above the pelvis."""
    out, rest = np.array(pos, dtype=np.float64), rest_world()
    if present.all():
        return out
    height = lambda p: p[..., 2]  # noqa: E731
    top = height(rest[_J["neck"]])
    hips, shoulders = _lines(out, "hip"), _lines(out, "shoulder")
    rest_hips, rest_shoulders = _lines(rest, "hip"), _lines(rest, "shoulder")
    known = [j for j in SPINE if present[j]]
    for i, j in enumerate(SPINE):
        if present[j]:
            continue
        below = [k for k in known if SPINE.index(k) < i]
        above = [k for k in known if SPINE.index(k) > i]
        lo, hi = (below[-1], above[0]) if above else (below[-2], below[-1])
        f = float(np.clip(height(rest[j]) / top, 0.0, 1.0))
        left, rest_left = (1 - f) * hips + f * shoulders, (1 - f) * rest_hips + f * rest_shoulders
        scale = float(np.median(np.linalg.norm(out[:, hi] - out[:, lo], axis=-1))
                      / np.linalg.norm(rest[hi] - rest[lo]))
        out[:, j] = _attach(out[:, lo], out[:, hi] - out[:, lo], left,
                            (rest[j], rest[lo], rest[hi] - rest[lo], rest_left), scale)
    chest, neck = _J["spine3"], _J["neck"]
    for side in SIDES:
        collar, shoulder = _J[f"{side}_collar"], _J[f"{side}_shoulder"]
        if not present[collar]:
            scale = float(np.median(np.linalg.norm(out[:, shoulder] - out[:, chest], axis=-1))
                          / np.linalg.norm(rest[shoulder] - rest[chest]))
            out[:, collar] = _attach(out[:, chest], out[:, shoulder] - out[:, chest], out[:, neck] - out[:, chest],
                                     (rest[collar], rest[chest], rest[shoulder] - rest[chest], rest[neck] - rest[chest]),
                                     scale)
    leg = _leg_scale(out)
    for side in SIDES:
        hip, knee, ankle, toe = (_J[f"{side}_{n}"] for n in ("hip", "knee", "ankle", "foot"))
        if not present[toe]:
            axis = _hinge(out[:, knee] - out[:, hip], out[:, ankle] - out[:, knee], hips)
            up = np.broadcast_to(UP, axis.shape)
            level = _attach(out[:, ankle], up, axis, (rest[toe], rest[ankle], UP, rest_hips), leg)
            shank = out[:, ankle] - out[:, knee]
            along = _attach(out[:, ankle], shank, axis, (rest[toe], rest[ankle], rest[ankle] - rest[knee], rest_hips),
                            leg)
            lift = out[:, ankle, 2] - np.quantile(out[:, ankle, 2], GROUND_QUANTILE)
            w = np.clip((lift - FOOT_LEVEL_M) / FOOT_FREE_M, 0.0, 1.0)[:, None]
            out[:, toe] = (1.0 - w) * level + w * along
    return out


JITTER_FLOOR_M = 0.005  # estimated keypoint jitter below this is left alone (clean mocap, HumanML3D: ~0.002 m)
SMOOTH_WINDOW_S = 0.35  # the jitter filter's window (a quadratic fitted over it): 7 frames at 20 fps


def jitter(pos: np.ndarray) -> float:
    """The keypoints' frame-to-frame noise (m, per coordinate) of positions (T, J, 3): from the median
    absolute second difference, which for independent noise of std s is 0.6745 * sqrt(6) * s, and which
    motion itself barely reaches on most joints and frames."""
    if len(pos) < 3:
        return 0.0
    return float(np.median(np.abs(np.diff(pos, 2, axis=0))) / (0.6745 * np.sqrt(6.0)))


def smooth_jitter(pos: np.ndarray, fps: float, noise: float) -> tuple[np.ndarray, float]:
    """Positions with a Savitzky-Golay filter (quadratic, ``SMOOTH_WINDOW_S``) over time where ``noise``,
    the ``jitter`` of their keypoints, is above ``JITTER_FLOOR_M`` (video keypoints), as they are
    otherwise; and the window (s, 0: not filtered)."""
    window = int(round(SMOOTH_WINDOW_S * fps)) | 1
    if noise < JITTER_FLOOR_M or window < 5 or len(pos) <= window:
        return pos, 0.0
    return savgol_filter(pos, window, 2, axis=0, mode="interp"), window / fps


# Distances besides the bones that one pose of the skeleton fixes: across the pelvis and across the chest.
_RIGID = tuple((_J[a], _J[b]) for a, b in (
    ("left_hip", "right_hip"), ("left_hip", "spine1"), ("right_hip", "spine1"),
    ("left_collar", "right_collar"), ("left_collar", "neck"), ("right_collar", "neck")))
EDGES = tuple((int(PARENTS[j]), j) for j in range(1, NUM_JOINTS)) + _RIGID
PROJECTION_SWEEPS = 24
STEADY_TOL_M = 5e-4  # an edge this near its length is on the skeleton
_EDGE_A, _EDGE_B = (np.array(x) for x in zip(*EDGES, strict=True))
_INCIDENCE = np.zeros((NUM_JOINTS, len(EDGES)))
_INCIDENCE[_EDGE_A, np.arange(len(EDGES))], _INCIDENCE[_EDGE_B, np.arange(len(EDGES))] = 0.5, -0.5
_SHARE = _INCIDENCE / np.abs(_INCIDENCE).sum(axis=1, keepdims=True) * 0.5  # a joint: the mean of its edges' moves
_SHARE_A, _SHARE_B = _SHARE[_EDGE_A, np.arange(len(EDGES))], _SHARE[_EDGE_B, np.arange(len(EDGES))]


def edge_lengths(pos: np.ndarray) -> np.ndarray:
    """The ``EDGES``' lengths (T, E) in every frame of positions (T, 22, 3)."""
    return np.linalg.norm(pos[:, _EDGE_B] - pos[:, _EDGE_A], axis=-1)


def steady_lengths(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Positions (T, 22, 3) moved as little as they can be onto one skeleton: each bone (and the pelvis's
    and chest's cross distances) at ``target`` (E,), the clip's median lengths. Each of up to
    ``PROJECTION_SWEEPS`` sweeps moves both joints of every edge halfway to its length at once, a joint by
    the mean of its edges' moves; the sweeps stop once every edge is within ``STEADY_TOL_M`` of its length
    (clean positions: at once). Per-frame length noise is taken out where it is, instead of being carried
    down the chain by stacking measured bone directions."""
    joints = np.ascontiguousarray(np.transpose(pos, (1, 2, 0)), dtype=np.float64)  # (22, 3, T): frames innermost
    _sweeps(joints, _EDGE_A, _EDGE_B, _SHARE_A, _SHARE_B, np.asarray(target, dtype=np.float64), PROJECTION_SWEEPS,
            STEADY_TOL_M)
    return np.ascontiguousarray(np.transpose(joints, (2, 0, 1)))


@njit(**JIT)
def _sweeps(p: np.ndarray, a: np.ndarray, b: np.ndarray, share_a: np.ndarray, share_b: np.ndarray,
            target: np.ndarray, sweeps: int, tol: float) -> None:
    """``steady_lengths``' sweeps on joints ``p`` (22, 3, T) in place, compiled: each edge e (joints a[e]
    to b[e]) is measured and its move shared out to its joints (``_SHARE``'s entries share_a, share_b) in
    one loop over the frames, which LLVM runs several frames to a vector; a frame's arithmetic is its
    own (the clip's largest excess is the only reduction across frames)."""
    frames = p.shape[2]
    move = np.empty_like(p)
    excess = np.empty(frames)
    for _ in range(sweeps):
        move[:] = 0.0
        worst = 0.0
        for e in range(len(a)):
            i, k, goal, wa, wb = a[e], b[e], target[e], share_a[e], share_b[e]
            for t in range(frames):
                dx, dy, dz = p[k, 0, t] - p[i, 0, t], p[k, 1, t] - p[i, 1, t], p[k, 2, t] - p[i, 2, t]
                n = math.sqrt(dx * dx + dy * dy + dz * dz)
                off = n - goal
                excess[t] = abs(off)
                c = off / max(n, 1e-12)
                vx, vy, vz = c * dx, c * dy, c * dz
                move[i, 0, t] += wa * vx
                move[i, 1, t] += wa * vy
                move[i, 2, t] += wa * vz
                move[k, 0, t] += wb * vx
                move[k, 1, t] += wb * vy
                move[k, 2, t] += wb * vz
            worst = max(worst, excess.max())
        if worst < tol:
            return
        p += move


def skeleton(lengths: np.ndarray) -> np.ndarray:
    """Offsets (22, 3): the mean SMPL bone directions at ``lengths`` (E,), the ``EDGES``' lengths (the
    bones first); offsets[0] the mean skeleton's pelvis rest position."""
    return offsets_at_lengths(np.r_[0.0, lengths[:NUM_JOINTS - 1]])


_TORSO = tuple(_J[n] for n in ("pelvis", "spine1", "spine2", "spine3", "neck", "left_collar", "right_collar"))
# The torso's measured directions: its bones (spine1-spine2, spine2-spine3, spine3-neck, neck-head, the collars'
# to the shoulders), then the right-to-left lines (hips, shoulders, collars).
_TORSO_A, _TORSO_B = (np.array([_J[pair[i]] for pair in (
    ("spine1", "spine2"), ("spine2", "spine3"), ("spine3", "neck"), ("neck", "head"), ("left_collar", "left_shoulder"),
    ("right_collar", "right_shoulder"), ("right_hip", "left_hip"), ("right_shoulder", "left_shoulder"),
    ("right_collar", "left_collar"))]) for i in range(2))
# The limbs: (top, middle, end, tip (None: the hand, if given), the hinge axis at rest (world), the top's parent).
_LIMBS = tuple((f"{s}_hip", f"{s}_knee", f"{s}_ankle", f"{s}_foot", (0.0, 1.0, 0.0)) for s in SIDES) + tuple(
    (f"{s}_shoulder", f"{s}_elbow", f"{s}_wrist", None, (0.0, 0.0, -1.0 if s == "left" else 1.0)) for s in SIDES)
_TOP, _MID, _END = (np.array([_J[limb[i]] for limb in _LIMBS]) for i in range(3))
_LEG_TIP = np.array([_J[limb[3]] for limb in _LIMBS[:2]])
_LIMB_AXIS = np.array([limb[4] for limb in _LIMBS])
_WRISTS = _END[2:]


def _torso_pairs(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (primary, secondary) directions (..., 7, 3) that turn the ``_TORSO`` joints (module doc)."""
    d = p[..., _TORSO_B, :] - p[..., _TORSO_A, :]
    bones, (hips, shoulders, collars) = d[..., :6, :], np.moveaxis(unit(d[..., 6:, :]), -2, 0)
    mid = 0.5 * (p[..., _J["left_hip"], :] + p[..., _J["right_hip"], :])
    torso = bones[..., 2, :]
    primary = np.concatenate([hips[..., None, :], bones], axis=-2)
    secondary = np.stack((p[..., _J["spine1"], :] - mid, hips, hips + shoulders, collars, collars, torso, torso),
                         axis=-2)
    return primary, secondary


def _rest_turn(rest_primary: np.ndarray, rest_secondary: np.ndarray) -> np.ndarray:
    """(J, 3, 3): what a measured frame (primary, secondary) is multiplied by to give the global rotation,
    SMPL body -> world, that turns the rest pair onto the measured pair."""
    return np.swapaxes(orthonormal_frame(rest_primary, rest_secondary), -1, -2) @ R0


@cache
def _rest_terms(hands: bool) -> dict[str, np.ndarray]:
    """What ``global_rotations`` takes from the rest skeleton (the same for every clip), with or without
    the hands: the torso's and the limbs' ``_rest_turn``, the limbs' rest upper bones and hinge axes in
    the SMPL body frame."""
    rest = rest_world()
    upper, lower = rest[_MID] - rest[_TOP], rest[_END] - rest[_MID]
    ends = [rest[_LEG_TIP] - rest[_END[:2]]] + ([HAND_OFFSETS @ R0.T] if hands else [])
    count = len(ends) * 2
    out = {"torso": _rest_turn(*_torso_pairs(rest)),
           "limbs": _rest_turn(np.concatenate([upper, lower, *ends]),
                               np.concatenate([_LIMB_AXIS, _LIMB_AXIS, _LIMB_AXIS[:count]])),
           "axis": _LIMB_AXIS @ R0, "upper": upper @ R0}
    for value in out.values():
        value.flags.writeable = False
    return out


def global_rotations(pos: np.ndarray, hands: np.ndarray | None = None) -> np.ndarray:
    """Global rotations (T, 22, 3, 3) posing the SMPL skeleton along complete joint positions (T, 22, 3);
    ``hands`` (T, 2, 3), left and right, give the wrists' rotations (module doc). Two batched solves: the
    torso's joints, then the four limbs, whose hinge axes start from their parents' rotations."""
    t, rest = len(pos), _rest_terms(hands is not None)
    g = np.empty(pos.shape[:2] + (3, 3))
    g[:, _TORSO] = orthonormal_frame(*_torso_pairs(pos)) @ rest["torso"]
    upper, lower = pos[:, _MID] - pos[:, _TOP], pos[:, _END] - pos[:, _MID]
    parent = g[:, PARENTS[_TOP]]  # (T, 4, 3, 3)
    carried = np.einsum("tlij,lj->tli", parent, rest["axis"])
    along = unit(np.einsum("tlij,lj->tli", parent, rest["upper"]))
    turn = shortest_rotations(along.reshape(-1, 3), unit(upper).reshape(-1, 3)).reshape(t, -1, 3, 3)
    axis = _hinge(upper, lower, np.einsum("tlij,tlj->tli", turn, carried))
    ends = [pos[:, _LEG_TIP] - pos[:, _END[:2]]] + ([hands - pos[:, _WRISTS]] if hands is not None else [])
    count = len(ends) * 2
    joints = np.concatenate([_TOP, _MID, _END[:count]])
    g[:, joints] = orthonormal_frame(np.concatenate([upper, lower, *ends], axis=1),
                                     np.concatenate([axis, axis, axis[:, :count]], axis=1)) @ rest["limbs"]
    if hands is None:
        g[:, _WRISTS] = g[:, _MID[2:]]  # wrists without hands turn with the forearm
    for leaf in ("left_foot", "right_foot", "head"):
        g[:, _J[leaf]] = g[:, PARENTS[_J[leaf]]]
    return g


def local_quaternions(glob: np.ndarray) -> np.ndarray:
    """Local rotations (T, 22, 4) wxyz from global ones (T, 22, 3, 3); joint 0 keeps its global rotation.
    The globals are products of orthonormal frames, so the locals are rotations to rounding and are
    converted as they are (``assume_valid``: no re-orthonormalisation, the same quaternions 10x faster)."""
    local = np.empty_like(glob)
    local[:, 0] = glob[:, 0]
    local[:, 1:] = np.swapaxes(glob[:, PARENTS[1:]], -1, -2) @ glob[:, 1:]
    quats = Rotation.from_matrix(local.reshape(-1, 3, 3), assume_valid=True).as_quat()
    return quats[:, [3, 0, 1, 2]].reshape(-1, NUM_JOINTS, 4)  # xyzw -> wxyz
