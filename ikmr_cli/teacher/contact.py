"""Foot contact on the scaled targets: feet the source plants stay planted and on the floor.

Contact comes from the source: the refinement plants the source's heels down and slow
(``source_contacts``), the IK teacher its low ankles that do not shuffle (``teacher.ik.planted_feet``).
During a planted run the ankle target holds the run's mean horizontal position (the source's own drift is
not copied) and the clip's lowest height, i.e. the floor (no bobbing, and no stance foot left hovering
where the source's floor is uneven); a short linear ramp on both sides of a run blends into the free
target, so the target never jumps. No ankle target is lower than the clip's lowest planted height, so a
foot is never asked to sink.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.ndimage import gaussian_filter1d

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import SMPL_JOINTS, HumanMotion
from ikmr_cli.jit import JIT
from ikmr_cli.robot.flight import GRAVITY, contact_runs, grounding_shift, run_bounds
from ikmr_cli.teacher.scaling import FLOOR_BAND, floor_lines

RAMP_S = 0.1  # blend time on each side of a contact run

# The source's foot contacts (``source_contacts``): a foot enters stance when its ankle or its toe is
# within ENTER of that joint's floor and slower than ENTER's speed, and stays in it until neither is
# within EXIT (hysteresis: a foot hovering at one threshold does not flicker). Heights in m above the
# joint's own floor line (the ankle sits ~8 cm above the sole: its floor is its standing height), speeds
# in m/s of the joint, from positions low-passed over SPEED_SMOOTH_S; both for a body of the mean SMPL
# leg length and scaled with the clip's (so that a clip in another unit gets the same contacts).
ENTER = (0.03, 0.4)
EXIT = (0.06, 0.8)
SPEED_SMOOTH_S = 0.05
FOOT_JOINTS = {"ankle": ("left_ankle", "right_ankle"), "toe": ("left_foot", "right_foot")}

# Flight (``source_vertical``): both feet above FLIGHT_HEIGHT[0] (m above each joint's floor line, for the
# mean leg), until one is back within FLIGHT_HEIGHT[1] (a standing foot can be 3 cm above a drifting
# floor's line); heights low-passed over FLIGHT_SMOOTH_S (s); a run shorter than FLIGHT_MIN_FRAMES is no
# flight, and neither is one in which the pelvis rises less than FLIGHT_RISE of a free fall's rise over
# the same time (feet up on the hands, as in a cartwheel).
FLIGHT_HEIGHT = (0.04, 0.035)
FLIGHT_SMOOTH_S = 0.05
FLIGHT_MIN_FRAMES = 2
FLIGHT_RISE = 0.5
# A root noisier than NOISY_ROOT_M (m, ``root_noise``; clean mocap: under 0.2 cm) is low-passed over
# STEADY_S (s) for the floor lines and a held-up body's height, its flights found on heights low-passed
# over NOISY_SMOOTH_S (s) that clear the thresholds by NOISE_MARGIN times the noise left.
NOISY_ROOT_M = 0.005
STEADY_S = 0.2
NOISY_SMOOTH_S = 0.1
NOISE_MARGIN = 3.0


# The SMPL indices of each part's (left, right) joints, and of every part's pair in ``FOOT_JOINTS``'s order.
_FOOT_INDEX = {part: [SMPL_JOINTS.index(j) for j in joints] for part, joints in FOOT_JOINTS.items()}
_ALL_PARTS = tuple(FOOT_JOINTS)
_FEET = np.array(sum(_FOOT_INDEX.values(), []))


def source_contacts(joint_pos: np.ndarray, fps: float, leg: float = canonical.MEAN_LEG_M,
                    parts: tuple[str, ...] = _ALL_PARTS) -> np.ndarray:
    """Left/right stance (T, 2) bool of a human clip from its joint positions (T, 22, 3), z up, in the
    unit of ``leg`` (its leg length, ``canonical.leg_length``): a foot is down when any of its ``parts``
    (``FOOT_JOINTS`` keys) is; ``("ankle",)`` gives heel contact, the flat-foot phase of a stance (the
    toe-off that follows is the toe's alone)."""
    feet = joint_pos[:, sum((_FOOT_INDEX[p] for p in parts), [])]
    enter, stay = _conditions(feet, _heights(feet[..., 2], fps, leg), fps, leg)
    return _stance(enter, stay)


def stance_and_heel(joint_pos: np.ndarray, fps: float, leg: float = canonical.MEAN_LEG_M) -> tuple[np.ndarray, np.ndarray]:
    """``source_contacts`` of both feet with every part and with the heel alone, each part's floor and
    speed computed once."""
    feet = np.take(joint_pos, _FEET, axis=1)
    enter, stay = _conditions(feet, _heights(feet[..., 2], fps, leg), fps, leg)
    both = hysteresis(*(np.concatenate([c[:, :2] | c[:, 2:], c[:, :2]], axis=1) for c in (enter, stay)))
    return both[:, :2].copy(), both[:, 2:].copy()


def _stance(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """Left/right stance (T, 2) from where each part of each foot may enter and stay (T, 2P), parts'
    pairs side by side: a foot is down when any of its parts is."""
    pairs = (len(enter), -1, 2)
    return hysteresis(enter.reshape(pairs).any(axis=1), stay.reshape(pairs).any(axis=1))


def _conditions(feet: np.ndarray, heights: np.ndarray, fps: float, leg: float) -> tuple[np.ndarray, np.ndarray]:
    """Where each foot joint (T, J, 3), ``heights`` (T, J) above its floor line, may enter stance and
    where it may stay in it (T, J) bool each."""
    v = _speed(feet, fps) * (canonical.MEAN_LEG_M / leg)
    return (heights <= ENTER[0]) & (v <= ENTER[1]), (heights <= EXIT[0]) & (v <= EXIT[1])


def _heights(z: np.ndarray, fps: float, leg: float) -> np.ndarray:
    """Heights (T, 2P) in mean-leg metres of the foot joints at heights ``z`` (T, 2P), parts' pairs side
    by side, each above its part's floor line (the line of the pair's lower joint; for the ankles
    ``scaling.source_floor``)."""
    scale = leg / canonical.MEAN_LEG_M
    pairs = z.reshape(len(z), -1, 2)
    floors = floor_lines(pairs.min(axis=2), fps, band=FLOOR_BAND * scale)  # (T, P): all parts in one pass
    return ((pairs - floors[:, :, None]) / scale).reshape(z.shape)


def source_vertical(joint_pos: np.ndarray, fps: float, leg: float = canonical.MEAN_LEG_M
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The source's flights (T,) bool and its pelvis height (T,) rebuilt from its feet, of joint
    positions (T, 22, 3) z up in the unit of ``leg`` (as in ``source_contacts``).

    A flight is a run of frames in which both feet are off the floor: every part of both feet higher
    than ``FLIGHT_HEIGHT[0]`` above its floor line until one comes back within ``FLIGHT_HEIGHT[1]``.
    Height alone decides it: a foot pushing off moves fast while it is still on the floor, so the
    stance contacts' speed rule would start a flight before the body has left the ground. The heights
    and the pelvis are low-passed over ``FLIGHT_SMOOTH_S`` (root noise lifts both feet at once); a run
    shorter than ``FLIGHT_MIN_FRAMES``, or whose pelvis rises above the line from take-off to landing by
    less than ``FLIGHT_RISE`` of g T^2 / 8 (T: from the last frame before to the first after), is none.

    The height is the pelvis's with its lowest foot part on that part's floor line, plus what a
    low-passed lowest part has above ``FLIGHT_HEIGHT[0]`` (a body held up on its hands or a bar), and a
    flight follows the free fall from take-off to landing (``robot.flight``'s grounding on the source).

    Where the root is noisy (``root_noise`` over ``NOISY_ROOT_M``) the floor lines and that low-pass are
    taken with the root low-passed over ``STEADY_S``: noise on the root translation then reaches neither
    the stance height, which comes from the legs, nor the floor (the minima a floor line is fitted to
    would follow the noise down); the feet's heights are then moved by their median over the stance
    frames (``source_contacts`` of the low-passed pose), as the low-pass moves a dynamic clip's floor
    too. Its flights are found on heights low-passed over ``NOISY_SMOOTH_S`` and must enter, stay and
    rise ``NOISE_MARGIN`` times the noise that low-pass leaves above the thresholds. A clean root keeps
    its own floor: a low-passed one would lift a run's floor by the pelvis's dip in stance."""
    scale = leg / canonical.MEAN_LEG_M
    root = joint_pos[:, :1]
    pelvis = root[:, 0, 2] / scale
    noise, steady, smooth = root_noise(pelvis), root, FLIGHT_SMOOTH_S
    if noise > NOISY_ROOT_M:
        steady = gaussian_filter1d(root, STEADY_S * fps, axis=0, mode="nearest")
        smooth = NOISY_SMOOTH_S
    feet = np.take(joint_pos, _FEET, axis=1)
    if steady is root:
        lowest = held = _heights(feet[..., 2], fps, leg).min(axis=1)
    else:
        feet = feet + (steady - root)
        heights = _heights(feet[..., 2], fps, leg)
        lift = (root[:, 0, 2] - steady[:, 0, 2]) / scale
        lowest = heights.min(axis=1) + lift  # the raw root's feet on the steady floor
        # the steady floor is off by the low-pass of the motion: stance feet put it back
        stance = _stance(*_conditions(feet, heights, fps, leg)).any(axis=1)
        lowest = lowest - (_median(lowest[stance]) if stance.any() else 0.0)
        held = lowest - lift
    low, high = lowest, pelvis
    if len(low) > 1:  # both tracks in one filter pass
        low, high = gaussian_filter1d(np.stack([lowest, pelvis]), smooth * fps, axis=-1, mode="nearest")
    left = noise / np.sqrt(2.0 * np.sqrt(np.pi) * max(smooth * fps, 1.0))  # white noise after the low-pass
    flight = _flights(low, high, fps, NOISE_MARGIN * left)
    aloft = np.maximum(held - FLIGHT_HEIGHT[0], 0.0)
    height = pelvis - grounding_shift(lowest, pelvis, flight, fps, FLIGHT_HEIGHT[0], aloft=aloft)
    return flight, height * scale


def _flights(low: np.ndarray, pelvis: np.ndarray, fps: float, margin: float) -> np.ndarray:
    """``source_vertical``'s flights (T,) from the low-passed lowest foot height and pelvis height (T,),
    both in mean-leg metres, with thresholds raised by ``margin`` (m)."""
    flight = hysteresis(low > FLIGHT_HEIGHT[0] + margin, low > FLIGHT_HEIGHT[1] + margin)
    for start, stop in contact_runs(flight):
        a, b = max(start - 1, 0), min(stop, len(low) - 1)
        span = max(b - a, 1) / fps
        chord = np.interp(np.arange(start, stop), [a, b], pelvis[[a, b]])
        rise = float((pelvis[start:stop] - chord).max())
        if stop - start < FLIGHT_MIN_FRAMES or rise < FLIGHT_RISE * GRAVITY * span ** 2 / 8 + margin:
            flight[start:stop] = False
    return flight


def root_noise(z: np.ndarray) -> float:
    """Robust estimate (m) of frame-to-frame noise on a height track (T,): the median absolute deviation
    of its third differences, as the std of white noise that gives it (a body's own motion, smooth at the
    frame rate, hardly reaches them: a 20 cm bob at 1 Hz reads as 0.5 mm at 30 fps)."""
    if len(z) < 4:
        return 0.0
    d3 = np.diff(z, 3)
    return float(1.4826 * _median(np.abs(d3 - _median(d3))) / np.sqrt(20.0))


def _median(x: np.ndarray) -> float:
    """``np.median`` of finite values (n,), n > 0, by one partition: the middle value, or the mean of the
    middle two."""
    lo, hi = (len(x) - 1) // 2, len(x) // 2
    part = np.partition(x, [lo, hi])
    return float((part[lo] + part[hi]) / 2)


def motion_contacts(motion: HumanMotion) -> np.ndarray:
    """``source_contacts`` of a clip (its joint positions by the clip's own forward kinematics)."""
    return source_contacts(canonical.joint_positions(motion), motion.fps, canonical.leg_length(motion.offsets))


def _speed(pos: np.ndarray, fps: float) -> np.ndarray:
    """Speed (T, F) of points (T, F, 3), from positions low-passed over ``SPEED_SMOOTH_S``: the central
    difference inside, one-sided at the ends (``np.gradient``'s), on a (F, 3, T) copy whose rows are
    contiguous (one filter pass and three row sums rather than a strided filter and a norm)."""
    if len(pos) < 2:
        return np.zeros(pos.shape[:2])
    smooth = gaussian_filter1d(np.ascontiguousarray(pos.transpose(1, 2, 0)), SPEED_SMOOTH_S * fps, axis=-1,
                               mode="nearest")
    dt = 1.0 / fps
    vel = np.empty_like(smooth)
    vel[..., 1:-1] = (smooth[..., 2:] - smooth[..., :-2]) / (2.0 * dt)
    vel[..., 0] = (smooth[..., 1] - smooth[..., 0]) / dt
    vel[..., -1] = (smooth[..., -1] - smooth[..., -2]) / dt
    vel *= vel
    return np.sqrt(vel[:, 0] + vel[:, 1] + vel[:, 2]).T


def horizontal_speed(points: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed (T, F) of points (T, F, 3), low-passed as ``_speed``'s."""
    return _speed(points * np.array([1.0, 1.0, 0.0]), fps)


def between(mask: np.ndarray, anchor: np.ndarray, within: np.ndarray) -> np.ndarray:
    """Frames (T, F) of ``mask`` with an ``anchor`` frame both before and after them in the same run of
    ``within`` (all (T, F) bool; ``mask`` and ``anchor`` inside ``within``), along axis 0."""
    t = np.arange(len(mask)).reshape((-1,) + (1,) * (mask.ndim - 1))
    run_start = np.maximum.accumulate(np.where(~within, t, -1), axis=0)  # last frame outside a run
    last = np.maximum.accumulate(np.where(anchor, t, -1), axis=0)
    late = len(mask)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(anchor, t, late), axis=0), axis=0), axis=0)
    run_stop = np.flip(np.minimum.accumulate(np.flip(np.where(~within, t, late), axis=0), axis=0), axis=0)
    return mask & (last > run_start) & (nxt < run_stop)


def hysteresis(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """On from a frame where ``enter`` holds until the first frame where ``stay`` does not (``enter``
    implies ``stay``), along axis 0; vectorised: on where the last enter is later than the last exit."""
    t = np.arange(len(enter)).reshape((-1,) + (1,) * (enter.ndim - 1))
    last_in = np.maximum.accumulate(np.where(enter, t, -1), axis=0)
    last_out = np.maximum.accumulate(np.where(~stay, t, -1), axis=0)
    return last_in > last_out


def plant_feet(ankle_pos: np.ndarray, fps: float, planted: np.ndarray) -> np.ndarray:
    """Planted ankle targets (T, F, 3) from scaled ankles (T, F, 3) and the planted mask (T, F).

    Each run's target is blended in, one run after the other, with its weight: 1 inside the run, falling
    linearly to 0 over ``RAMP_S`` on each side. A frame within reach of several runs' ramps (runs closer
    than two ramps) gets them in the runs' order: a frame's k-th blend is its k-th run's, for all frames
    of both feet at once."""
    ramp = max(1, int(round(RAMP_S * fps)))
    n, feet = ankle_pos.shape[:2]
    row = n + ramp + 1  # a foot's frames in a line, then free frames that no ramp crosses
    line = np.zeros((feet, row, 3), ankle_pos.dtype)
    line[:, :n] = ankle_pos.transpose(1, 0, 2)
    lowest = line[:, :n, 2].min(axis=1)
    down = np.zeros((feet, row), bool)
    down[:, :n] = planted.T
    start, stop = run_bounds(down.ravel())
    flat = line.reshape(-1, 3)
    if len(start):
        held = np.empty((len(start), 3), ankle_pos.dtype)
        held[:, :2] = _run_means(flat[:, :2], start, stop, zero=row - 1)
        held[:, 2] = lowest[start // row]
        _blend(flat, start, stop, held, ramp, n, row)
    z = line[:, :n, 2]
    np.maximum(z, lowest[:, None], out=z)
    return line[:, :n].transpose(1, 0, 2).copy()


@njit(**JIT)
def _blend(flat: np.ndarray, start: np.ndarray, stop: np.ndarray, held: np.ndarray, ramp: int, n: int,
           row: int) -> None:
    """``plant_feet``'s blends in place: each frame of each foot's line (``row`` frames a foot, the first
    ``n`` real) takes the held targets (R, 3) of the runs ``[start, stop)`` (R,) whose ramps reach it,
    one after the other in the runs' order, with weight 1 - gap / (ramp + 1) (in (0, 1]: frames beyond
    a ramp are out of reach); one compiled pass over the frames."""
    first = 0  # the first run whose ramp reaches this frame or a later one
    for q in range(flat.shape[0]):
        while first < len(stop) and stop[first] + ramp <= q:
            first += 1
        if q % row >= n:
            continue  # the free frames
        run = first
        while run < len(start) and start[run] - ramp <= q:
            gap = max(max(start[run] - q, q - (stop[run] - 1)), 0)
            w = 1.0 - gap / (ramp + 1)
            for c in range(3):
                flat[q, c] = w * held[run, c] + (1.0 - w) * flat[q, c]
            run += 1


def _run_means(x: np.ndarray, start: np.ndarray, stop: np.ndarray, zero: int) -> np.ndarray:
    """Means (R, D) of ``x`` (N, D) over the ranges ``[start, stop)`` (R,), in ``x``'s dtype, summed row
    after row as ``np.mean`` over axis 0 adds them; ``x[zero]`` is a row of zeros (the padding)."""
    length = stop - start
    k = np.arange(length.max())[:, None]
    rows = x[np.where(k < length, start + k, zero)]  # (L, R, D): the runs' k-th rows, then zeros
    return (rows.sum(axis=0) / length[:, None]).astype(x.dtype, copy=False)
