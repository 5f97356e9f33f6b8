"""Retarget whole clips in memory with a checkpoint or with the IK baseline, as ``ikmr convert`` does.

ikmr: ``pipeline.infer.retarget_clips``, the converter's own inference path (windows packed across
clips, transfer, stitch, decode, limits, ground, the guard), on ``HumanMotion`` records instead of files. IK: ``teacher.retarget_ik`` clip by clip (it clamps and
grounds itself). A ``MotionCache`` keeps retargeted clips on disk per (method, clip, noise) so that an
interrupted or repeated evaluation does not redo them.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ikmr_cli import __version__
from ikmr_cli.errors import InputError
from ikmr_cli.files import NpzReadError, open_npz, save_npz
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.io.readers import NotAMotion, read_motion, scan_motion_files
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import checkpoint_sha256, load_checkpoint
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.pipeline.guard import GuardReport
from ikmr_cli.pipeline.infer import inference_settings, retarget_clips
from ikmr_cli.pipeline.windows import WindowSpec
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.refine import RefineConfig
from ikmr_cli.teacher import retarget_ik
from ikmr_cli.teacher.ik import ik_settings
from ikmr_cli.teacher.pairs import clip_id

IK = "ik"
IKMR_KIND = "ikmr"


@dataclass(frozen=True)
class Clip:
    """One evaluation clip: its id, source file, the file's sha256 (cache key) and the motion at the model rate."""

    id: str
    path: Path
    sha256: str
    motion: HumanMotion

    @property
    def frames(self) -> int:
        return self.motion.num_frames


def load_clips(data: Path, ids: tuple[str, ...] = ()) -> list[Clip]:
    """Every motion file under ``data`` (or those whose clip id is in ``ids``), resampled to the model rate;
    a dangling link or a link loop in the tree is named on stderr and left out."""
    data = Path(data)
    root = data if data.is_dir() else data.parent
    clips = []
    tree = scan_motion_files(data)
    for link, reason in tree.broken:
        print(f"notice: {link}: {reason}; skipped", file=sys.stderr)
    for path in tree.files:
        cid = clip_id(path, root)
        if ids and cid not in ids:
            continue
        try:
            motion = read_motion(path, fps=ft.MODEL_FPS)
        except NotAMotion:
            continue
        clips.append(Clip(cid, path, hashlib.sha256(path.read_bytes()).hexdigest(), motion))
    if not clips:
        raise InputError(f"{data}: no motion clips" + (f" with the ids {', '.join(ids[:4])}" if ids else ""))
    return clips


@dataclass
class Method:
    """One retargeting method under evaluation: the IK baseline or a checkpoint."""

    name: str
    kind: str  # IK or IKMR_KIND
    key: str  # what cached outputs are keyed on (weights sha256, or the IK baseline's version)
    path: Path | None = None
    card: dict = field(default_factory=dict)
    model: IKMR | None = None
    guard: list[GuardReport] = field(default_factory=list)  # of the last ``retarget`` (checkpoints)
    refine: bool = True  # checkpoints: the converter's refinement of the network's output (robot.refine)

    @property
    def settings(self) -> str:
        """What besides ``key`` its outputs depend on (the inference path's settings; "" for IK)."""
        return inference_settings(self.refinement) if self.kind == IKMR_KIND else ""

    @property
    def refinement(self) -> RefineConfig | None:
        return RefineConfig() if self.refine else None

    @property
    def window(self) -> WindowSpec:
        w = self.card["window"]
        return WindowSpec(int(w["length"]), int(w["overlap"]))

    @property
    def parent(self) -> str | None:
        """sha256 of the checkpoint this one was finetuned from (None when pretrained)."""
        return self.card.get("finetune", {}).get("parent_sha256")


def ik_method() -> Method:
    return Method(name="IK (mink)", kind=IK, key=f"ik-{__version__}-{ik_settings()}")


def checkpoint_method(path: Path | str, refine: bool = True) -> Method:
    """A checkpoint as a method, named by its file stem (the card says what it is); ``refine`` False:
    without the refinement, named "<stem> unrefined"."""
    path = Path(path).with_suffix(".safetensors")
    model, card = load_checkpoint(path)
    return Method(name=path.stem + ("" if refine else " unrefined"), kind=IKMR_KIND, key=checkpoint_sha256(path),
                  path=path, card=card, model=model, refine=refine)


def retarget(method: Method, motions: list[HumanMotion], kin: G1Kinematics) -> list[RobotMotion]:
    """Every clip retargeted by ``method`` (clips at the model rate); a checkpoint's guard reports are
    kept in ``method.guard`` (one per clip, in order)."""
    if method.kind == IK:
        return [retarget_ik(m) for m in motions]
    out = retarget_clips(method.model, method.card, motions, kin, refinement=method.refinement)
    method.guard = [r.guard for r in out]
    return [r.motion for r in out]


@dataclass(frozen=True)
class MotionCache:
    """Retargeted clips on disk, one npz per (method key, clip content, noise std, seed); ``root`` None: off."""

    root: Path | None

    def _path(self, method: Method, clip_sha: str, noise: float, seed: int) -> Path:
        key = json.dumps([method.key, clip_sha, round(float(noise), 9), seed, __version__]
                         + ([method.settings] if method.settings else []))
        return self.root / f"{hashlib.sha256(key.encode()).hexdigest()[:24]}.npz"

    def get(self, method: Method, clip_sha: str, noise: float, seed: int) -> RobotMotion | None:
        if self.root is None:
            return None
        path = self._path(method, clip_sha, noise, seed)
        try:
            with open_npz(path) as z:
                return RobotMotion(float(z["fps"]), z["root_pos"], z["root_quat"], z["dof_pos"], str(z["source"]))
        except NpzReadError:
            return None  # absent or unreadable: recompute

    def put(self, method: Method, clip_sha: str, noise: float, seed: int, motion: RobotMotion) -> None:
        if self.root is None:
            return
        save_npz(self._path(method, clip_sha, noise, seed),
                 {"fps": np.float64(motion.fps), "root_pos": motion.root_pos, "root_quat": motion.root_quat,
                  "dof_pos": motion.dof_pos, "source": np.str_(motion.source)})
