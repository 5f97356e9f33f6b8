"""The motion synthesiser: varied, physically plausible SMPL motion written in the AMASS SMPL-H layout.

A generator (synth.gait, synth.actions) makes body angles, a heading and flight phases; this module
turns them into a clip: joint ranges enforced, the root placed so that the feet carry the body (the
lowest sole points are pinned: their horizontal motion relative to the pelvis moves the pelvis
instead, so a stance foot does not slide), the lowest sole point on z = 0, flights ballistic.
Clips are seeded and deterministic; files carry ``ikmr_synth = 1`` so tools can tell them from
captured data. Body shapes vary (betas, gender); the skeleton comes from ``rest_offsets`` exactly as
the AMASS reader builds it, so a reader sees the same body the synthesiser planted on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from ikmr_cli.errors import UsageError
from ikmr_cli.files import save_npz
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import NUM_JOINTS
from ikmr_cli.human.skeleton import GENDERS, normalize_gender, rest_offsets
from ikmr_cli.synth.actions import ACTIONS, action, jumps, random_poses
from ikmr_cli.synth.gait import Leg, gait, locomotion_plan
from ikmr_cli.synth.pose import (
    GRAVITY,
    RANGES,
    J,
    Track,
    ease,
    posed_quats,
    smooth_noise,
    standing,
)

LOCOMOTION = ("walk", "walk_slow", "walk_fast", "jog", "run", "backwards", "sidestep", "turn", "turn_in_place")
KINDS: tuple[str, ...] = (*LOCOMOTION, *ACTIONS, "jump", "jump_forward", "transition", "random")
DATASET = "IKMRSynth"
SOLE_POINTS = ("left_heel", "left_toe", "right_heel", "right_toe")
_CONTACT_SIGMA_M = 0.01  # soles within about this height of the lowest one share the ground contact


def _generate(kind: str, n: int, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator,
              leg: Leg) -> Track:
    """The raw track of one kind (transitions chain the other kinds)."""
    if kind in LOCOMOTION:
        return gait(locomotion_plan(kind, n, fps, rng), fps, base, yaw0, rng, leg)
    if kind in ACTIONS:
        return action(kind, n, fps, base, yaw0, rng)
    if kind in ("jump", "jump_forward"):
        return jumps(n, fps, base, yaw0, rng, forward=kind == "jump_forward")
    if kind == "random":
        return random_poses(n, fps, base, yaw0, rng)
    if kind == "transition":
        return _transition(n, fps, base, yaw0, rng, leg)
    raise UsageError(f"unknown motion kind '{kind}' (known: {', '.join(KINDS)})")


def _transition(n: int, fps: float, base: np.ndarray, yaw0: float, rng: np.random.Generator,
                leg: Leg, blend_s: float = 0.5) -> Track:
    """Two to four kinds one after another, each cross-faded into the next over ``blend_s``."""
    parts = [k for k in KINDS if k not in ("transition", "random", "turn_in_place")]
    count = int(np.clip(rng.integers(2, 5), 1, max(1, n // int(2.5 * fps))))
    kinds = rng.choice(parts, size=count, replace=False)
    k = int(blend_s * fps)
    cuts = np.sort(rng.uniform(0.25, 0.75, count - 1)) if count > 1 else np.zeros(0)
    lengths = np.diff(np.r_[0, np.round(cuts * n), n]).astype(int) + k * (np.arange(count) > 0)
    out: Track | None = None
    for kind, length in zip(kinds, lengths, strict=True):
        seg = _generate(str(kind), int(length), fps, base, out.yaw[-1] if out else yaw0, rng, leg)
        out = seg if out is None else _crossfade(out, seg, k)
    return out


def _crossfade(a: Track, b: Track, k: int) -> Track:
    """``a`` followed by ``b``, the last k frames of ``a`` blended into the first k of ``b``."""
    w = ease((np.arange(k) + 0.5) / k)
    mid = a.angles[-k:] * (1 - w)[:, None, None] + b.angles[:k] * w[:, None, None]
    yaw_mid = a.yaw[-k:] * (1 - w) + (b.yaw[:k] - b.yaw[0] + a.yaw[-1]) * w
    return Track(
        np.concatenate([a.angles[:-k], mid, b.angles[k:]]),
        np.concatenate([a.yaw[:-k], yaw_mid, b.yaw[k:] - b.yaw[0] + a.yaw[-1]]),
        np.concatenate([a.airborne[:-k], a.airborne[-k:] | b.airborne[:k], b.airborne[k:]]),
        np.concatenate([a.air_speed[:-k], np.fmax(a.air_speed[-k:], b.air_speed[:k]), b.air_speed[k:]]),
        np.concatenate([a.support[:-k], np.maximum(a.support[-k:], b.support[:k]), b.support[k:]]),
    )


def _heel(toe_offset: np.ndarray) -> np.ndarray:
    """The heel point in the ankle frame: behind the ankle, at the toe joint's height."""
    return np.array([0.0, toe_offset[1], -0.4 * toe_offset[2]])


def leg_geometry(offsets: np.ndarray) -> Leg:
    """The left leg's geometry for the gait model (the right one mirrors it)."""
    toe = offsets[J["left_foot"]]
    return Leg(thigh=float(np.linalg.norm(offsets[J["left_knee"]])),
               shank=float(np.linalg.norm(offsets[J["left_ankle"]])),
               drop=float(-toe[1]), heel=float(-_heel(toe)[2]), toe=float(toe[2]), offsets=offsets)


def sole_points(joint_pos: np.ndarray, global_rot: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 4, 3) heel and toe points of both feet (SOLE_POINTS order): the toe is the SMPL foot joint,
    the heel a point behind the ankle at the toe's height in the foot frame."""
    points = []
    for side in ("left", "right"):
        heel_local = _heel(offsets[J[f"{side}_foot"]])
        ankle = J[f"{side}_ankle"]
        points += [joint_pos[:, ankle] + global_rot[:, ankle] @ heel_local, joint_pos[:, J[f"{side}_foot"]]]
    return np.stack(points, axis=1)


def _flight_segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where ``mask`` is true."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2], edges[1::2], strict=True))


def solve_root(track: Track, offsets: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis world positions (T, 3) and local rotations (T, 22, 4) wxyz for a track.

    Contact soles (those within a centimetre or so of the lowest) are pinned: the pelvis moves by
    minus their weighted mean horizontal motion relative to it; the lowest sole sits on z = 0.
    Flights keep a constant horizontal velocity and follow a ballistic arc between take-off and
    landing (never letting a sole below the ground). A track with a planned ``root`` (the gaits,
    whose legs are solved for it) keeps its horizontal path and its flight heights.
    """
    quats = posed_quats(track.angles, track.yaw)
    joint_pos, global_rot = human_fk(quats, np.zeros(3), offsets)
    soles = sole_points(joint_pos, global_rot, offsets)
    height = soles[..., 2]
    support = np.repeat(track.support, 2, axis=1)  # heel and toe of each foot
    lowest = np.where(support > 0, height, np.inf).min(axis=1)
    lowest = np.where(np.isfinite(lowest), lowest, height.min(axis=1))
    weight = np.exp(-np.maximum(height - lowest[:, None], 0) / _CONTACT_SIGMA_M) * support
    weight = np.where(weight.sum(1, keepdims=True) > 0, weight, 1.0) * ~track.airborne[:, None]
    pair = weight[1:] + weight[:-1]
    motion = np.diff(soles[..., :2], axis=0)
    step = -(pair[..., None] * motion).sum(1) / np.maximum(pair.sum(1), 1e-12)[:, None]
    z = -height.min(axis=1)
    air_steps = track.airborne[1:] | track.airborne[:-1]
    t = np.arange(track.yaw.size) / fps
    for a, b in _flight_segments(air_steps):
        before, after = step[a - 1] if a > 0 else None, step[b] if b < step.shape[0] else None
        ground = [s for s in (before, after) if s is not None]
        speed = np.nanmax(track.air_speed[a:b + 1]) if np.isfinite(track.air_speed[a:b + 1]).any() else np.nan
        if np.isfinite(speed):
            heading = track.yaw[a]
            step[a:b] = speed / fps * np.array([np.cos(heading), np.sin(heading)])
        elif ground:
            step[a:b] = np.mean(ground, axis=0)
        t0, t1 = t[a], t[b]
        arc = np.interp(t[a:b + 1], [t0, t1], [z[a], z[b]]) + 0.5 * GRAVITY * (t[a:b + 1] - t0) * (t1 - t[a:b + 1])
        z[a:b + 1] = np.maximum(arc, z[a:b + 1])
    xy = np.vstack([np.zeros((1, 2)), np.cumsum(step, axis=0)])
    if track.root is not None:  # a planned path: its horizontal motion, its flights (soles kept up)
        xy = track.root[:, :2] - track.root[0, :2]
        z = np.where(track.airborne, np.maximum(track.root[:, 2], -height.min(axis=1)), -height.min(axis=1))
    return np.column_stack([xy, z]), quats


_LEGS = [J[f"{s}_{j}"] for s in ("left", "right") for j in ("hip", "knee", "ankle", "foot")]


def _living(rng: np.random.Generator, n: int, fps: float, pelvis: bool = True) -> np.ndarray:
    """A slow wobble of about a degree on the free axes of the trunk, head and arms (and of the
    pelvis unless ``pelvis`` is false: a gait's legs are solved for its pelvis posture; people never
    hold still); the legs are left as generated, so planted soles stay flat."""
    free = RANGES[..., 1] > RANGES[..., 0]
    free[_LEGS] = False
    free[0] &= pelvis
    return smooth_noise(rng, n, fps, (NUM_JOINTS, 3), 0.8, np.radians(1.0)) * free


def sample_body(rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """Random body shape: betas (16) with the first ten ~ N(0, 1) (clipped to +-2.5), and a gender."""
    betas = np.zeros(16)
    betas[:10] = np.clip(rng.normal(0.0, 1.0, 10), -2.5, 2.5)
    return betas, str(rng.choice(GENDERS))


def synthesize_clip(kind: str, seed: int, duration_s: float, fps: float = 30.0,
                    betas: np.ndarray | None = None, gender: str | None = None) -> dict[str, np.ndarray]:
    """One synthetic clip as the arrays of an AMASS SMPL-H ``*_poses.npz`` (plus ``ikmr_synth``).

    ``betas`` / ``gender`` default to a random body drawn from the seed.
    """
    if kind not in KINDS:
        raise UsageError(f"unknown motion kind '{kind}' (known: {', '.join(KINDS)})")
    if not (10.0 <= fps <= 240.0) or not (duration_s > 0):
        raise UsageError(f"need 10 <= fps <= 240 and a positive duration, got fps={fps}, duration_s={duration_s}")
    rng = np.random.default_rng(seed)
    body_betas, body_gender = sample_body(rng)
    if betas is not None:
        given = np.asarray(betas, dtype=np.float64).reshape(-1)[:16]
        body_betas = np.zeros(16)
        body_betas[: given.size] = given
    gender = body_gender if gender is None else normalize_gender(gender)
    n = max(2, int(round(duration_s * fps)))
    offsets = rest_offsets(gender, body_betas)
    track = _generate(kind, n, fps, standing(rng), rng.uniform(0, 2 * np.pi), rng, leg_geometry(offsets))
    track.angles = track.angles + _living(rng, n, fps, pelvis=track.root is None)
    root, quats = solve_root(track, offsets, fps)
    poses = np.zeros((n, 156))
    poses[:, : 3 * NUM_JOINTS] = Rotation.from_quat(quats.reshape(-1, 4), scalar_first=True).as_rotvec().reshape(n, -1)
    return {
        "poses": poses,
        "trans": root - offsets[0],
        "betas": body_betas,
        "gender": np.array(gender),
        "mocap_framerate": np.array(float(fps)),
        "dmpls": np.zeros((n, 8)),
        "ikmr_synth": np.array(1),
    }


def write_clip(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an npz atomically (temp name in the same folder, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    save_npz(path, arrays)


@dataclass
class SynthSummary:
    """What ``synthesize_dataset`` wrote."""

    files: list[Path] = field(default_factory=list)
    frames: int = 0
    seconds: float = 0.0
    per_kind: dict[str, int] = field(default_factory=dict)


def synthesize_dataset(out_dir: str | Path, n_clips: int = 24, seed: int = 0, minutes: float = 4.0,
                       kinds: tuple[str, ...] | list[str] = KINDS, fps: float = 30.0,
                       dataset: str = DATASET, progress: bool = False) -> SynthSummary:
    """Write ``out_dir/<dataset>/S<nn>/<kind>_<index>_poses.npz`` clips, ``minutes`` of motion in all.

    Kinds are dealt in turn (every kind appears once ``n_clips >= len(kinds)``); clip lengths vary
    around the mean (at least 2 s); each subject (about one per six clips) has its own body shape.
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise UsageError(f"unknown motion kind(s) {unknown or kinds} (known: {', '.join(KINDS)})")
    if n_clips < 1 or not minutes > 0:
        raise UsageError(f"need at least one clip and positive minutes, got {n_clips} clips, {minutes} min")
    rng = np.random.default_rng([seed, 0])
    subjects = [sample_body(np.random.default_rng([seed, 1, s])) for s in range(max(1, math.ceil(n_clips / 6)))]
    weights = rng.uniform(0.7, 1.3, n_clips)
    durations = np.maximum(2.0, weights / weights.sum() * minutes * 60.0)
    summary = SynthSummary()
    for i in tqdm(range(n_clips), desc="synth", unit="clip", disable=not progress):
        kind, subject = kinds[i % len(kinds)], i % len(subjects)
        betas, gender = subjects[subject]
        clip_seed = int(np.random.SeedSequence([seed, 2, i]).generate_state(1)[0])
        arrays = synthesize_clip(kind, clip_seed, float(durations[i]), fps, betas, gender)
        path = Path(out_dir) / dataset / f"S{subject + 1:02d}" / f"{kind}_{i:04d}_poses.npz"
        write_clip(path, arrays)
        summary.files.append(path)
        summary.frames += arrays["poses"].shape[0]
        summary.seconds += arrays["poses"].shape[0] / fps
        summary.per_kind[kind] = summary.per_kind.get(kind, 0) + 1
    return summary
