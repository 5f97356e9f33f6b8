"""Which foot stands at each frame of a G1 trajectory: the rule ``foot_skating`` and ``swing_clearance`` judge by.

A foot *touches* when its lowest sole point is within the contact band of the floor and moves vertically
slower than the contact speed (``Sweep.feet_down``, the feet the floor forces act on). Height alone does
not tell a standing foot from a swing foot that skims the floor, so a foot *stands* only while its
contact point (``sweep.contact_track``, the material sole points that touch) is also still:

- a touching foot starts to stand at a frame where its contact point moves slower than ``enter_speed``
  over both steps around the frame, and keeps standing until a frame where it touches no more or moves
  faster than ``stay_speed`` (hysteresis: a planted foot's small slips do not flicker it out of stance);
- a swing shorter than ``min_phase_s`` between two stances, the foot touching throughout, is a slip
  of the standing foot (its speed counts as skating);
- a stance shorter than ``min_phase_s`` is a swing foot brushing the floor.

A swing foot that never rises above the band is a separate finding (``swing_clearance``), not sliding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ikmr_cli.teacher.contact import hysteresis


@dataclass(frozen=True)
class StanceRule:
    """Thresholds of the stance rule (see the module docstring)."""

    band: float = 0.03  # m: the contact band the swing clearance is judged against
    enter_speed: float = 0.3  # m/s of the contact point below which a touching foot starts to stand
    stay_speed: float = 0.5  # m/s above which a standing foot leaves stance
    min_phase_s: float = 0.1  # s: shorter stances and in-band swings are absorbed by their neighbours


def frame_ranges(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) ranges of the True runs of a boolean frame mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def contact_speed(track: np.ndarray, fps: float) -> np.ndarray:
    """(T, F) speed (m/s) of each foot's contact point at a frame: the larger of its two steps (into and
    out of the frame; the one step at either end), so a frame is still only if the foot is still around it."""
    step = np.linalg.norm(np.diff(track, axis=0), axis=-1) * fps  # (T-1, F)
    if step.shape[0] == 0:
        return np.zeros(track.shape[:2])
    padded = np.concatenate([step[:1], step, step[-1:]])
    return np.maximum(padded[:-1], padded[1:])


def stance(touching: np.ndarray, track: np.ndarray, fps: float, rule: StanceRule = StanceRule()) -> np.ndarray:
    """(T, F) bool: the feet that stand (module docstring; always touching ones) from the touching mask
    (T, F) and the contact tracks (T, F, 2, m)."""
    speed = contact_speed(track, fps)
    out = hysteresis(touching & (speed <= rule.enter_speed), touching & (speed <= rule.stay_speed))
    shortest = max(int(round(rule.min_phase_s * fps)), 1)
    T = out.shape[0]
    for k in range(out.shape[1]):
        for a, b in frame_ranges(~out[:, k]):
            if 0 < a and b < T - 1 and b - a + 1 < shortest and touching[a : b + 1, k].all():
                out[a : b + 1, k] = True
        for a, b in frame_ranges(out[:, k]):
            if b - a + 1 < shortest:
                out[a : b + 1, k] = False
    return out


@dataclass(frozen=True)
class Swing:
    """A swing phase of one foot: inclusive frames and the peak height of its lowest sole point (m)."""

    foot: int
    first: int
    last: int
    peak: float


def swings(standing: np.ndarray, sole_height: np.ndarray, fps: float, rule: StanceRule = StanceRule()) -> list[Swing]:
    """The swing phases (runs of not standing at least ``min_phase_s`` long) of every foot."""
    shortest = max(int(round(rule.min_phase_s * fps)), 1)
    return [Swing(k, a, b, float(sole_height[a : b + 1, k].max()))
            for k in range(standing.shape[1]) for a, b in frame_ranges(~standing[:, k]) if b - a + 1 >= shortest]
