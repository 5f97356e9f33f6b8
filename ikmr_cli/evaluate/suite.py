"""``ikmr eval``: the IK baseline and each checkpoint side by side on held-out clips, every figure measured.

Order of work: load and resample the clips; per method (IK first: it is also the teacher the others are
compared with) retarget the clean clips under the clock, then the clean-output figures (``quality``, with
the body's vertical motion against the scaled source: ``vertical``);
the robustness sweep over root-noise stds (``robustness``; noisy outputs cached per method, clip and
std); the latent correlation of each checkpoint on the (human clip, IK output) pairs.
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from ikmr_cli import __version__
from ikmr_cli.errors import UsageError
from ikmr_cli.evaluate.quality import Quality, quality, timed_retarget
from ikmr_cli.evaluate.robustness import RobustnessPoint, robustness
from ikmr_cli.evaluate.runner import Clip, Method, MotionCache, checkpoint_method, ik_method, load_clips
from ikmr_cli.evaluate.vertical import source_tracks
from ikmr_cli.model import features as ft
from ikmr_cli.model.features import PairClip
from ikmr_cli.model.latent import LatentReport, latent_correlation
from ikmr_cli.physics.curate import CurationThresholds
from ikmr_cli.physics.tracker import TrackerConfig
from ikmr_cli.pipeline.windows import WindowSpec
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion

DEFAULT_NOISES = (0.0, 0.01, 0.02, 0.05, 0.1)

# The clips the PD tracker still follows (Quality.curated_fraction). This tracker has no balance controller,
# so every real clip needs the pelvis assist (measured: 0.74-1.22 body weights on average for a pretrained
# model's outputs of the 35 training clips, 0.17-1.0 for the IK teacher's), and most saturate its bound
# (1.5 BW) at some frame; the tracker's own defaults (0.25 BW mean, 1.0 peak) keep none of them. These
# keep the clips the simulated robot still followed (joint and key-body error) without carrying more than
# its own weight on average or large assist torques, and drop the ones it could not (cartwheels, jumps
# down, fast runs).
TRACKER_CURATION = CurationThresholds(
    mean_force_bw=1.1, peak_force_bw=TrackerConfig().max_force_bw, mean_torque=60.0,
    mean_joint_err=0.1, mean_body_err=0.1,
)  # fmt: skip


def default_cache() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ikmr" / "eval"


@dataclass(frozen=True)
class EvalConfig:
    noises: tuple[float, ...] = DEFAULT_NOISES  # root-translation noise stds (m)
    seed: int = 0
    ids: tuple[str, ...] = ()  # only these clip ids of the data folder (empty: all)
    cache: Path | None = field(default_factory=default_cache)
    curation: CurationThresholds = TRACKER_CURATION
    progress: bool = True
    unrefined: bool = False  # also each checkpoint without the refinement (robot.refine)


@dataclass
class Evaluation:
    """Everything ``ikmr eval`` measured (what evaluation.md and evaluation.json are written from)."""

    command: str
    data: str
    clips: list[dict]
    methods: list[dict]
    quality: list[Quality]
    robustness: list[RobustnessPoint]
    latent: dict[str, LatentReport]
    noises: list[float]
    seed: int
    environment: dict

    def to_dict(self) -> dict:
        return {
            "command": self.command, "data": self.data, "clips": self.clips, "methods": self.methods,
            "quality": [q.to_dict() for q in self.quality], "robustness": [asdict(p) for p in self.robustness],
            "latent": {k: {"ids": r.ids, "max": r.max, "mean_diagonal": r.mean_diagonal,
                           "mean_off_diagonal": r.mean_off_diagonal, "corr": r.corr.tolist()}
                       for k, r in self.latent.items()},
            "noises": self.noises, "seed": self.seed, "environment": self.environment,
        }


def describe(method: Method) -> dict:
    """What the methods table says about a method (from its card)."""
    out = {"name": method.name, "kind": method.kind, "path": str(method.path) if method.path else None,
           "sha256": method.key if method.path else None, "parent_sha256": method.parent, "refine": method.refine}
    if method.path:
        fine, train = method.card.get("finetune", {}), method.card.get("training", {})
        out["stage"] = "finetuned" if fine else "pretrained"
        out["steps"] = fine.get("steps") if fine else train.get("steps")
        out["curation"] = fine.get("curation", {}).get("summary")
        out["train_clips"] = (fine.get("data") or train.get("data") or {}).get("clips") or \
            (train.get("data") or {}).get("train_clips")
    return out


def latent_pairs(clips: list[Clip], teacher: list[RobotMotion], kin: G1Kinematics) -> list[PairClip]:
    """Each held-out human clip paired with its IK output, as features."""
    inputs = [ft.human_inputs(c.motion) for c in clips]
    return [PairClip(id=c.id, kind="real", xa=xa, yb=ft.robot_features(t, kin.spec), sa=root.static)
            for c, (root, xa), t in zip(clips, inputs, teacher, strict=True)]


def environment() -> dict:
    return {"ikmr_version": __version__, "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
            "cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version()}


def evaluate(checkpoints: list[Path], data: Path, cfg: EvalConfig = EvalConfig(), command: str = "") -> Evaluation:
    """Run every measurement of ``ikmr eval`` (see the module docstring)."""
    clips = load_clips(data, cfg.ids)
    methods = [ik_method(), *(checkpoint_method(p) for p in checkpoints)]
    if cfg.unrefined:
        methods += [checkpoint_method(p, refine=False) for p in checkpoints]
    names = [m.name for m in methods]
    if len(set(names)) != len(names):
        raise UsageError(f"two checkpoints share a name ({', '.join(names[1:])}): give them distinct file stems")
    kin = G1Kinematics()
    window = next((m.window for m in methods if m.path), WindowSpec())
    clean: dict[str, list[RobotMotion]] = {}
    results: list[Quality] = []
    sources = source_tracks([c.motion for c in clips])
    for method in methods:
        outputs, seconds = timed_retarget(method, clips, kin)
        clean[method.name] = outputs
        teacher = clean[methods[0].name]
        results.append(quality(method, clips, outputs, seconds, teacher, method.window if method.path else window,
                               kin, cfg.curation, sources))
    points = robustness(methods, clips, clean, list(cfg.noises), kin, MotionCache(cfg.cache), cfg.seed, cfg.progress)
    latent = {}
    if len(clips) >= 2:
        pairs = latent_pairs(clips, clean[methods[0].name], kin)
        latent = {m.name: latent_correlation(m.model, pairs) for m in methods if m.model is not None and m.refine}
    return Evaluation(
        command=command, data=str(data), clips=[{"id": c.id, "path": str(c.path), "frames": c.frames} for c in clips],
        methods=[describe(m) for m in methods], quality=results, robustness=points, latent=latent,
        noises=sorted(cfg.noises), seed=cfg.seed, environment=environment(),
    )
