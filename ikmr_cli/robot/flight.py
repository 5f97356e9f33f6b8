"""The root's height through stance and flight: planted feet on the floor, a ballistic arc between them.

A clip's frames are in stance or in flight (both of the source's feet off the floor:
``teacher.contact.source_vertical``). In stance the root is lowered or raised so that the lowest sole
point lies on z = 0: the height comes from the legs that stand. In a flight that starts and ends
inside the clip the root follows the parabola with the robot's gravity that leaves the take-off
frame's stance height and meets the landing frame's, over the source's flight time: the flight keeps
its duration, its arc is physical at the robot's size (the scaled human arc is not: scaling lengths
and not time scales g), and take-off and landing are continuous. A frame of the arc whose lowest sole
would be below the floor is lifted onto it. A run of feet-up frames longer than ``FLIGHT_MAX_S`` is
not a flight (hanging from a bar, sitting on a box): there, and where a flight has no take-off or
landing in the clip, a frame keeps what lies above ``band`` of its height, as every frame does outside
flights (a cartwheel's feet, up while the hands carry the body, do not pull it down).
"""

from __future__ import annotations

import numpy as np

from ikmr_cli.robot.temporal import smooth_clips

GRAVITY = 9.81  # m/s^2
FLIGHT_MAX_S = 0.8  # s: a free fall of 0.8 s rises 0.78 m, more than a standing jump


def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``[start, stop)`` frame ranges where ``mask`` (T,) is true."""
    return list(zip(*run_bounds(mask), strict=True))


def run_bounds(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``contact_runs`` as two arrays (R,): the runs' first frames and the frames after their last."""
    padded = np.zeros(len(mask) + 2, bool)
    padded[1:-1] = mask
    changes = np.flatnonzero(padded[1:] != padded[:-1])  # a start, then its stop, and so on
    return changes[::2], changes[1::2]


def ballistic_arc(start: float, stop: float, frames: int, fps: float, gravity: float = GRAVITY) -> np.ndarray:
    """Heights (frames,) of the free fall at ``gravity`` from ``start`` one frame before the first to
    ``stop`` one frame after the last."""
    span = (frames + 1) / fps
    tau = np.arange(1, frames + 1) / fps
    return start + (stop - start) * tau / span + 0.5 * gravity * tau * (span - tau)


def grounding_shift(lowest: np.ndarray, root_z: np.ndarray, flight: np.ndarray | None, fps: float,
                    band: float, gravity: float = GRAVITY, aloft: np.ndarray | None = None) -> np.ndarray:
    """How far (T,) to lower each frame's root (height ``root_z``, T) given its lowest sole point's
    height (``lowest``, T). Outside flights a frame keeps ``aloft`` (T) of its height above the floor,
    by default what lies above ``band``: a frame within the band of the floor stands on it. A flight's
    frames (runs of ``flight``, T, that start and end inside the clip and last at most ``FLIGHT_MAX_S``)
    go onto the free fall at ``gravity`` between the grounded take-off and landing frames, never with
    their lowest sole below the floor. ``flight`` None: no flights."""
    dz = lowest - (np.maximum(lowest - band, 0.0) if aloft is None else aloft)
    if flight is None:
        return dz
    grounded = root_z - dz
    for start, stop in contact_runs(flight):
        if start == 0 or stop == len(lowest) or (stop - start) / fps > FLIGHT_MAX_S:
            continue
        arc = ballistic_arc(grounded[start - 1], grounded[stop], stop - start, fps, gravity)
        dz[start:stop] = root_z[start:stop] - np.maximum(arc, root_z[start:stop] - lowest[start:stop])
    return dz


def levelled(goal_z: np.ndarray, z: np.ndarray, flight: np.ndarray, fps: float, smooth_s: float) -> np.ndarray:
    """Goal heights (T,) raised by the slow part of ``z`` (T) over them: their difference low-passed by
    a Gaussian of ``smooth_s`` (s) over the frames outside ``flight`` (T,) bool. The goals keep their
    motion (a walk's bob, a crouch), ``z`` sets their level (0: ``goal_z`` as it is)."""
    if smooth_s <= 0 or len(goal_z) == 0:
        return goal_z
    w = (~np.asarray(flight, bool)).astype(np.float64)
    if not w.any():
        return goal_z
    diff, weight = smooth_clips(np.stack([(z - goal_z) * w, w], axis=1), [len(w)], smooth_s * fps).T
    return goal_z + diff / np.maximum(weight, 1e-9)
