"""The paired training set: PAIRS_DIR/index.jsonl + one npz per clip (docs/architecture.md), as
features, a train/held-out split by clip id, and random windows of T_w frames.

Augmentation (each a copy of the clip with its own id suffix): the left-right mirror image of both the
human and the robot (``~mirror``), changed body proportions (``~body<k>``: the trunk and the arms
lengthened or shortened relative to the legs), and the pair played faster or slower (``~speed<k>``).
Overall body size needs no copies: every human input is measured in leg lengths. The teacher's targets keep the human's bone directions
and the robot's bone lengths, so a change of human bone lengths leaves the robot label as it is.

Each clip's features are computed once when the set is loaded; windows are then gathered from one
concatenated array per domain with a vectorised index, so sampling costs nothing next to a step.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ikmr_cli.errors import InputError
from ikmr_cli.files import NpzArrays, open_npz, read_jsonl
from ikmr_cli.human import canonical
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, HumanMotion
from ikmr_cli.human.resample import resample
from ikmr_cli.io.exports import resample_robot
from ikmr_cli.model import features as ft
from ikmr_cli.model.features import PairClip
from ikmr_cli.robot.g1 import G1Spec
from ikmr_cli.robot.mirror import mirror_robot
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.train.losses import Batch

PAIR_KEYS = {
    "fps": (), "human_quats": (None, NUM_JOINTS, 4), "human_root_pos": (None, 3),
    "human_offsets": (NUM_JOINTS, 3), "robot_dof_pos": (None, ft.NUM_DOF), "robot_root_pos": (None, 3),
    "robot_root_quat": (None, 4),
}


class PairsError(InputError):
    """A pairs directory or pair file that cannot be used (one line naming the file and the reason)."""


def read_index(pairs_dir: Path) -> list[dict]:
    """The finished clips listed in PAIRS_DIR/index.jsonl (the last line of an id wins)."""
    path = Path(pairs_dir) / "index.jsonl"
    if not path.is_file():
        raise PairsError(f"{path}: no index.jsonl (is this an `ikmr pairs` output directory?)")
    entries: dict[str, dict] = {}
    for n, entry in read_jsonl(path):
        if not isinstance(entry, dict) or "id" not in entry:
            raise PairsError(f"{path}: line {n} is not an index entry")
        entries[str(entry["id"])] = entry
    return list(entries.values())


def checked_array(path: Path, data: NpzArrays, key: str, shape: tuple) -> np.ndarray:
    arr = data[key]
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        raise PairsError(f"{path}: {key!r} has shape {arr.shape}, expected {shape}")
    if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
        raise PairsError(f"{path}: {key!r} is not finite numbers")
    return arr.astype(np.float64)


# Bones whose length the proportion augmentation changes (relative to the legs, which set the unit).
TRUNK_BONES = np.array([SMPL_JOINTS.index(n) for n in ("spine1", "spine2", "spine3", "neck", "head", "left_collar",
                                                       "right_collar")])
ARM_BONES = np.array([SMPL_JOINTS.index(f"{s}_{n}") for s in ("left", "right") for n in ("shoulder", "elbow", "wrist")])


def noisy_root_features(pos: np.ndarray, offsets: np.ndarray, fps: float, stds: np.ndarray,
                        rng: np.random.Generator) -> np.ndarray:
    """(K, T, HUMAN_DIM) human features with zero-mean Gaussian noise of each std (m) on the root
    translation (every joint moves with it): the robustness experiment's corruption, used as denoising
    augmentation (the robot target stays the clean one, so the network learns to filter root noise)."""
    out = []
    for std in stds:
        noise = rng.normal(0.0, std, size=(len(pos), 1, 3))
        out.append(ft.features_from_positions(pos + noise, offsets, fps)[0])
    return np.stack(out) if out else np.zeros((0, len(pos), ft.HUMAN_DIM), np.float32)


@dataclass(frozen=True)
class Augment:
    """Which augmented copies each clip gets: its mirror image, and ``bodies`` copies with trunk and
    arm lengths scaled by factors drawn from 1 +- ``body_range``."""

    mirror: bool = False
    bodies: int = 0
    body_range: float = 0.15
    speeds: int = 0  # copies played faster or slower, by a factor drawn log-uniformly from 1 / speed_range .. speed_range
    speed_range: float = 1.25


def _read_pair(path: Path) -> tuple[HumanMotion, RobotMotion]:
    with open_npz(path, PairsError) as data:
        a = {k: checked_array(path, data, k, shape) for k, shape in PAIR_KEYS.items()}
    frames = {len(a[k]) for k in PAIR_KEYS if k not in ("fps", "human_offsets")}
    if len(frames) != 1 or frames == {0}:
        raise PairsError(f"{path}: human and robot arrays disagree on the frame count ({sorted(frames)})")
    fps = float(a["fps"])
    human = HumanMotion(fps=fps, root_pos=a["human_root_pos"], quats=a["human_quats"], offsets=a["human_offsets"])
    robot = RobotMotion(fps=fps, root_pos=a["robot_root_pos"], root_quat=a["robot_root_quat"], dof_pos=a["robot_dof_pos"])
    return human, robot


def _played_at(human: HumanMotion, robot: RobotMotion, factor: float) -> tuple[HumanMotion, RobotMotion]:
    """Both sides of a pair played ``factor`` times faster, at the pair's rate (slerp for rotations, linear
    for positions and joints: the IK teacher labels poses, so a faster pose sequence keeps its labels)."""
    human = resample(replace(human, fps=human.fps * factor), human.fps)
    robot = resample_robot(replace(robot, fps=robot.fps * factor), robot.fps)
    n = min(human.num_frames, robot.num_frames)
    return (replace(human, root_pos=human.root_pos[:n], quats=human.quats[:n]),
            replace(robot, root_pos=robot.root_pos[:n], root_quat=robot.root_quat[:n], dof_pos=robot.dof_pos[:n]))


def _clip(cid: str, kind: str, pos: np.ndarray, offsets: np.ndarray, robot: RobotMotion, spec: G1Spec,
          noise_stds: np.ndarray, rng: np.random.Generator) -> PairClip:
    xa = ft.features_from_positions(pos, offsets, robot.fps)[0]
    noisy = noisy_root_features(pos, offsets, robot.fps, noise_stds, rng) if len(noise_stds) else None
    return PairClip(id=cid, kind=kind, xa=xa, yb=ft.robot_features(robot, spec),
                    sa=ft.skeleton_input(canonical.canonical_offsets(offsets)), xa_noisy=noisy)


def load_pair(path: Path, spec: G1Spec, clip_id: str = "", kind: str = "", noise_stds: tuple[float, ...] = (),
              seed: int = 0, augment: Augment = Augment()) -> list[PairClip]:
    """Read one pair npz (never unpickling) and compute its human and robot features: the clip first,
    then its augmented copies (``augment``); ``noise_stds`` adds one root-noise copy of the human
    features per std to each (seeded by ``seed`` and the clip id)."""
    path = Path(path)
    human, robot = _read_pair(path)
    cid = clip_id or path.stem
    rng = np.random.default_rng([seed, zlib.crc32(cid.encode())])
    stds = np.asarray(noise_stds, dtype=np.float64)
    try:
        pos = canonical.joint_positions(human)
        clips = [_clip(cid, kind, pos, human.offsets, robot, spec, stds, rng)]
        if augment.mirror:
            clips.append(_clip(f"{cid}~mirror", kind, canonical.mirror_positions(pos),
                               canonical.mirror_offsets(human.offsets), mirror_robot(robot), spec, stds, rng))
        for k in range(augment.bodies):
            offsets = np.array(human.offsets, dtype=np.float64)
            offsets[TRUNK_BONES] *= rng.uniform(1 - augment.body_range, 1 + augment.body_range)
            offsets[ARM_BONES] *= rng.uniform(1 - augment.body_range, 1 + augment.body_range)
            body = HumanMotion(fps=human.fps, root_pos=human.root_pos, quats=human.quats, offsets=offsets)
            clips.append(_clip(f"{cid}~body{k}", kind, canonical.joint_positions(body), offsets, robot, spec, stds, rng))
        for k in range(augment.speeds):
            fast_human, fast_robot = _played_at(human, robot, float(np.exp(rng.uniform(-1, 1) * np.log(augment.speed_range))))
            clips.append(_clip(f"{cid}~speed{k}", kind, canonical.joint_positions(fast_human), human.offsets, fast_robot,
                               spec, stds, rng))
    except ValueError as exc:
        raise PairsError(f"{path}: {exc}") from exc
    return clips


def load_pairs(pairs_dir: Path, spec: G1Spec, ids: list[str] | None = None, noise_stds: tuple[float, ...] = (),
               seed: int = 0, augment: Augment = Augment()) -> list[PairClip]:
    """Every finished clip of the index (or only ``ids``), in index order, each followed by its
    augmented copies."""
    index = read_index(pairs_dir)
    wanted = None if ids is None else set(ids)
    return [clip for e in index if wanted is None or str(e["id"]) in wanted
            for clip in load_pair(Path(pairs_dir) / f"{e['id']}.npz", spec, str(e["id"]), str(e.get("kind", "")),
                                  noise_stds, seed, augment)]


def read_holdout(value: str | None) -> tuple[str, ...]:
    """Held-out clip ids from a file (one id a line, # comments) or a comma-separated list."""
    if not value:
        return ()
    path = Path(value)
    if path.is_file():
        lines = (line.split("#", 1)[0].strip() for line in path.read_text().splitlines())
        return tuple(line for line in lines if line)
    return tuple(v.strip() for v in value.split(",") if v.strip())


class WindowSampler:
    """Random (or all non-overlapping) windows of ``window`` frames from a list of clips.

    Clips shorter than a window are padded by repeating their last frame, as the converter does. With
    ``noise_prob`` > 0 (and clips loaded with root-noise copies), each sampled window takes one of its
    clip's noisy human features with that probability.
    """

    def __init__(self, clips: list[PairClip], window: int, noise_prob: float = 0.0):
        if not clips:
            raise PairsError("no clips to sample windows from")
        self.window = window
        padded = [self._pad(c) for c in clips]
        self.xa = torch.from_numpy(np.concatenate([x for x, _ in padded]))
        copies = {0 if c.xa_noisy is None else len(c.xa_noisy) for c in clips}
        self.noise_prob = noise_prob if copies != {0} else 0.0
        if self.noise_prob > 0:
            if len(copies) != 1:
                raise PairsError("clips disagree on their number of root-noise copies")
            extra = [max(0, window - c.frames) for c in clips]
            self.xa_noisy = torch.from_numpy(np.concatenate(
                [np.pad(c.xa_noisy, ((0, 0), (0, e), (0, 0)), mode="edge") for c, e in zip(clips, extra, strict=True)],
                axis=1))
        self.yb = torch.from_numpy(np.concatenate([y for _, y in padded]))
        self.sa = torch.from_numpy(np.stack([c.sa for c in clips]))
        lengths = np.array([len(x) for x, _ in padded])
        self.begin = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self.starts = lengths - window + 1  # valid start positions per clip
        self.weight = self.starts / self.starts.sum()

    def _pad(self, clip: PairClip) -> tuple[np.ndarray, np.ndarray]:
        extra = max(0, self.window - clip.frames)
        return (np.pad(clip.xa, ((0, extra), (0, 0)), mode="edge"), np.pad(clip.yb, ((0, extra), (0, 0)), mode="edge"))

    def _gather(self, clip: np.ndarray, start: np.ndarray) -> Batch:
        idx = torch.from_numpy(self.begin[clip] + start)[:, None] + torch.arange(self.window)
        return Batch(xa=self.xa[idx], yb=self.yb[idx], sa=self.sa[torch.from_numpy(clip)])

    def sample(self, batch: int, rng: np.random.Generator) -> Batch:
        """``batch`` windows, clips drawn in proportion to their number of windows."""
        clip = rng.choice(len(self.starts), size=batch, p=self.weight)
        start = rng.integers(0, self.starts[clip])
        out = self._gather(clip, start)
        if self.noise_prob > 0:
            noisy = np.flatnonzero(rng.random(batch) < self.noise_prob)
            copy = torch.from_numpy(rng.integers(0, len(self.xa_noisy), size=len(noisy)))
            idx = torch.from_numpy(self.begin[clip[noisy]] + start[noisy])[:, None] + torch.arange(self.window)
            out.xa[torch.from_numpy(noisy)] = self.xa_noisy[copy[:, None], idx]
        return out

    def tiles(self, limit: int | None = None) -> Batch:
        """Non-overlapping windows covering every clip (at most ``limit``, spread over the clips)."""
        clip = np.concatenate([np.full(-(-s // self.window), i) for i, s in enumerate(self.starts)])
        start = np.concatenate([np.minimum(np.arange(0, s, self.window), s - 1) for s in self.starts])
        if limit is not None and len(clip) > limit:
            keep = np.linspace(0, len(clip) - 1, limit).round().astype(int)
            clip, start = clip[keep], start[keep]
        return self._gather(clip, start)
