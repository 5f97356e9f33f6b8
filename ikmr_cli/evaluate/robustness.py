"""Robustness to source noise (paper, "Comparison and Robustness Analysis"): zero-mean Gaussian noise of
a given std on the source root translation, then AKTE (key-joint drift from the clean output) and MKJA
(key-joint acceleration) of every method's output, on the same noisy inputs for every method.

The noise of a clip depends only on (seed, clip id, std), so reruns and every method see the same
samples. Per method and std the figures are pooled over clips, weighted by the frames each metric
averages over (what one long clip made of the clips would give).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from ikmr_cli import metrics
from ikmr_cli.evaluate.runner import Clip, Method, MotionCache, retarget
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses


def noisy_root(motion: HumanMotion, std: float, seed: int, clip_id: str) -> HumanMotion:
    """The clip with N(0, std^2) noise (m) added to every root translation coordinate of every frame."""
    if std == 0:
        return motion
    rng = np.random.default_rng([seed, zlib.crc32(clip_id.encode()), int(round(std * 1e6))])
    return replace(motion, root_pos=motion.root_pos + rng.normal(0.0, std, motion.root_pos.shape))


def key_joint_positions(motion: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """(T, K, 3) world positions of the AKTE/MKJA key joints (``metrics.KEY_JOINT_BODIES``)."""
    idx = [kin.body_index(b) for b in metrics.KEY_JOINT_BODIES]
    return body_poses(motion, kin)[0][:, idx]


def pooled(values: list[float], weights: list[int]) -> float:
    """Weighted mean of per-clip means (weights: how many samples each mean is over)."""
    return float(np.average(values, weights=weights))


@dataclass(frozen=True)
class RobustnessPoint:
    """One method at one noise std: pooled AKTE (m) and MKJA (m/s^2), and the per-clip values."""

    method: str
    noise: float
    akte_m: float
    mkja: float
    per_clip: dict[str, dict[str, float]]


def robustness_point(method: Method, clips: list[Clip], clean: list[RobotMotion], noise: float, kin: G1Kinematics,
                     cache: MotionCache, seed: int) -> RobustnessPoint:
    """AKTE and MKJA of ``method`` on ``clips`` with root noise ``noise`` (``clean``: its noise-free outputs)."""
    noisy: list[RobotMotion | None] = [clean[i] if noise == 0 else cache.get(method, c.sha256, noise, seed)
                                       for i, c in enumerate(clips)]
    todo = [i for i, m in enumerate(noisy) if m is None]
    if todo:
        fresh = retarget(method, [noisy_root(clips[i].motion, noise, seed, clips[i].id) for i in todo], kin)
        for i, motion in zip(todo, fresh, strict=True):
            cache.put(method, clips[i].sha256, noise, seed, motion)
            noisy[i] = motion
    per_clip = {}
    for clip, ref, out in zip(clips, clean, noisy, strict=True):
        ref_pos, out_pos = key_joint_positions(ref, kin), key_joint_positions(out, kin)
        per_clip[clip.id] = {"akte_m": metrics.akte(ref_pos, out_pos), "mkja": metrics.mkja(out_pos, out.fps)}
    frames = [c.frames for c in clips]
    return RobustnessPoint(
        method=method.name, noise=float(noise),
        akte_m=pooled([v["akte_m"] for v in per_clip.values()], frames),
        mkja=pooled([v["mkja"] for v in per_clip.values()], [max(f - 2, 1) for f in frames]),
        per_clip=per_clip,
    )


def robustness(methods: list[Method], clips: list[Clip], clean: dict[str, list[RobotMotion]], noises: list[float],
               kin: G1Kinematics, cache: MotionCache, seed: int = 0, progress: bool = True) -> list[RobustnessPoint]:
    """Every (method, noise std) point, methods in order, noise ascending."""
    jobs = [(m, s) for m in methods for s in sorted(noises)]
    return [robustness_point(m, clips, clean[m.name], s, kin, cache, seed)
            for m, s in tqdm(jobs, desc="robustness", disable=not progress, dynamic_ncols=True)]
