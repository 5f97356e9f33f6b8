"""Resampling a human clip to another frame rate: slerp for rotations, linear for the root."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from pytorch_kinematics import transforms as tf

from ikmr_cli.human.motion import HumanMotion

EXACT = 1e-6  # a new frame this close (in source frames) to a source frame is that frame


def resample(motion: HumanMotion, fps: float) -> HumanMotion:
    """The clip at ``fps``: frames at ``k / fps`` over the source's time span ``[0, (T-1) / fps_src]``.

    Each new frame lies between two source frames; rotations are slerped (shortest arc) and the root
    position is interpolated linearly, all joints and frames at once. Where every new frame falls on
    a source frame (120 -> 30 fps, the same rate) the frames are picked: slerp would return them.
    """
    frames = motion.num_frames
    if frames < 2:
        raise ValueError(f"{motion.source}: cannot resample a clip of {frames} frame(s)")
    src = source_times(frames, motion.fps, fps)
    picked = _on_source_frames(src)
    if picked is not None:
        return dataclasses.replace(motion, fps=float(fps), root_pos=motion.root_pos[picked],
                                   quats=motion.quats[picked])
    i0 = np.minimum(np.floor(src).astype(int), frames - 2)
    frac = src - i0
    root = motion.root_pos[i0] + frac[:, None] * (motion.root_pos[i0 + 1] - motion.root_pos[i0])
    q0, q1 = (_unit(torch.from_numpy(np.asarray(motion.quats[i], dtype=np.float64))) for i in (i0, i0 + 1))
    rel = tf.quaternion_multiply(tf.quaternion_invert(q0), q1)  # standardised: w >= 0, the short arc
    step = tf.quaternion_to_axis_angle(rel) * torch.from_numpy(frac)[:, None, None]
    quats = tf.quaternion_raw_multiply(q0, tf.axis_angle_to_quaternion(step)).numpy()
    return dataclasses.replace(motion, fps=float(fps), root_pos=root, quats=quats)


def exact_frames(frames: int, source_fps: float, fps: float) -> np.ndarray | None:
    """Indices of the source frames that are the frames at ``fps``, when every new frame falls on one
    (a whole ratio such as 120 -> 30 fps); None when resampling must interpolate. Readers use it to
    drop frames before converting rotations."""
    return _on_source_frames(source_times(frames, source_fps, fps))


def _on_source_frames(src: np.ndarray) -> np.ndarray | None:
    picked = np.rint(src).astype(int)
    return picked if np.abs(src - picked).max() < EXACT else None


def source_times(frames: int, source_fps: float, fps: float) -> np.ndarray:
    """Times of the frames at ``fps`` over the source's span, in (fractional) source frames."""
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"target fps must be positive, got {fps}")
    span = (frames - 1) / source_fps
    times = np.arange(int(np.floor(span * fps + 1e-9)) + 1) / fps
    return np.minimum(times * source_fps, frames - 1)


def _unit(q: torch.Tensor) -> torch.Tensor:
    return q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
