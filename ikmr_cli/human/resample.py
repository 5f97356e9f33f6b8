"""Resampling a human clip to another frame rate: slerp for rotations, linear for the root."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import HumanMotion


def resample(motion: HumanMotion, fps: float) -> HumanMotion:
    """The clip at ``fps``: frames at ``k / fps`` over the source's time span ``[0, (T-1) / fps_src]``.

    Each new frame lies between two source frames; rotations are slerped (shortest arc) and the root
    position is interpolated linearly, all joints and frames at once.
    """
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"target fps must be positive, got {fps}")
    frames = motion.num_frames
    if frames < 2:
        raise ValueError(f"{motion.source}: cannot resample a clip of {frames} frame(s)")
    span = (frames - 1) / motion.fps
    times = np.arange(int(np.floor(span * fps + 1e-9)) + 1) / fps
    src = np.minimum(times * motion.fps, frames - 1)
    i0 = np.minimum(np.floor(src).astype(int), frames - 2)
    frac = src - i0
    root = motion.root_pos[i0] + frac[:, None] * (motion.root_pos[i0 + 1] - motion.root_pos[i0])
    joints = motion.quats.shape[1]
    r0 = Rotation.from_quat(motion.quats[i0].reshape(-1, 4), scalar_first=True)
    r1 = Rotation.from_quat(motion.quats[i0 + 1].reshape(-1, 4), scalar_first=True)
    step = (r0.inv() * r1).as_rotvec() * np.repeat(frac, joints)[:, None]
    quats = (r0 * Rotation.from_rotvec(step)).as_quat(scalar_first=True).reshape(len(times), joints, 4)
    return dataclasses.replace(motion, fps=float(fps), root_pos=root, quats=quats)
