"""Kinematics-aware pretraining: random paired windows, the losses of ``losses.py``, AdamW with a cosine
schedule over the step or time budget, periodic validation on held-out clips, and a checkpoint that
can be resumed (weights + optimizer tensors in safetensors, everything else in JSON)."""

from __future__ import annotations

import fnmatch
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure
from safetensors.torch import load_file
from tqdm import tqdm

from ikmr_cli.errors import UsageError
from ikmr_cli.files import save_figure
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import load_checkpoint, save_checkpoint, save_tensors, write_json
from ikmr_cli.model.features import PairClip
from ikmr_cli.model.ikmr import IKMR, IKMRConfig
from ikmr_cli.pipeline.windows import WindowSpec
from ikmr_cli.robot.g1 import load_spec
from ikmr_cli.train.dataset import Augment, PairsError, WindowSampler, load_pairs, read_index
from ikmr_cli.train.losses import Batch, EndEffectorFK, LossWeights, pretrain_losses

RESUME_NAME = "resume"


@dataclass(frozen=True)
class PretrainConfig:
    """Everything a run depends on; stored in the card and in the resume state."""

    name: str = "ikmr_g1"
    steps: int = 6000  # step budget (the schedule's length unless the time budget ends first)
    minutes: float | None = None  # wall-clock budget; None: steps only (fully deterministic)
    batch: int = 64
    window: int = WindowSpec().length
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    val_every: int = 250
    val_windows: int = 512
    save_every: int = 1000
    holdout: tuple[str, ...] = ()
    # Denoising augmentation: one copy of each clip's human features per std (m) of Gaussian noise on the
    # source root; a window takes a noisy copy with probability noise_prob (targets stay clean).
    root_noise_stds: tuple[float, ...] = (0.02, 0.05, 0.1)
    noise_prob: float = 0.5
    augment: Augment = field(default_factory=lambda: Augment(mirror=True, bodies=1, speeds=1))
    device: str = "auto"
    model: IKMRConfig = field(default_factory=IKMRConfig)
    weights: LossWeights = field(default_factory=LossWeights)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["holdout"] = list(self.holdout)
        d["root_noise_stds"] = list(self.root_noise_stds)
        return d


@dataclass
class RunState:
    step: int = 0
    elapsed_s: float = 0.0
    curve: list[dict] = field(default_factory=list)


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"device {device!r} requested but CUDA is not available")
    return torch.device(device)


def progress_of(state: RunState, cfg: PretrainConfig) -> float:
    by_steps = state.step / cfg.steps
    by_time = state.elapsed_s / (cfg.minutes * 60.0) if cfg.minutes else 0.0
    return min(1.0, max(by_steps, by_time))


def learning_rate(progress: float, cfg: PretrainConfig) -> float:
    """Short warm-up then cosine decay to 5 % of the base rate."""
    warm = min(1.0, progress / 0.02)
    return cfg.lr * warm * (0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * progress)))


def to_device(batch: Batch, device: torch.device) -> Batch:
    return Batch(*(t.to(device, non_blocking=True) for t in (batch.xa, batch.yb, batch.sa)))


@torch.no_grad()
def validate(model: IKMR, tiles: Batch, weights: LossWeights, span: torch.Tensor, chunk: int = 256
             ) -> dict[str, float]:
    """Held-out losses plus the transfer's joint-angle RMSE (deg; ``span`` is upper - lower per joint)
    and root-height RMSE (cm) against the teacher."""
    device = span.device
    model.eval()
    sums: dict[str, float] = {}
    sq_joint = sq_height = 0.0
    n = len(tiles.xa)
    for i in range(0, n, chunk):
        b = to_device(Batch(tiles.xa[i:i + chunk], tiles.yb[i:i + chunk], tiles.sa[i:i + chunk]), device)
        for k, v in pretrain_losses(model, b, weights).items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(b.xa)
        pred = model.transfer(b.xa, b.sa)
        sq_joint += float((((pred - b.yb)[..., ft.R_DOF] * 0.5 * span) ** 2).mean(dim=(1, 2)).sum())
        sq_height += float(((pred - b.yb)[..., ft.R_HEIGHT] ** 2).mean(dim=1).sum())
    model.train()
    out = {f"val_{k}": v / n for k, v in sums.items()}
    out["val_joint_rmse_deg"] = math.degrees(math.sqrt(sq_joint / n))
    out["val_height_rmse_cm"] = 100.0 * math.sqrt(sq_height / n)
    return out


def _split(pairs_dir: Path, holdout: tuple[str, ...]) -> tuple[list[str], list[str]]:
    """Train and held-out ids; ``holdout`` holds ids or shell patterns (``amass_like__cmu_02_*``: a
    whole subject or source kind)."""
    ids = [str(e["id"]) for e in read_index(pairs_dir)]
    unknown = sorted(p for p in holdout if not fnmatch.filter(ids, p))
    if unknown:
        print(f"note: held-out ids not in {pairs_dir}: {', '.join(unknown[:5])}", file=sys.stderr)
    held = {i for p in holdout for i in fnmatch.filter(ids, p)}
    train = [i for i in ids if i not in held]
    if not train:
        raise PairsError(f"{pairs_dir}: no training clips left after the hold-out list")
    return train, [i for i in ids if i in held]


def _data_summary(clips: list[PairClip], val: list[PairClip], pairs_dir: Path) -> dict:
    kinds: dict[str, int] = {}
    for c in clips:
        kinds[c.kind or "unknown"] = kinds.get(c.kind or "unknown", 0) + 1
    return {"pairs_dir": str(pairs_dir), "train_clips": len(clips), "train_frames": int(sum(c.frames for c in clips)),
            "train_kinds": kinds, "heldout_clips": [c.id for c in val],
            "heldout_frames": int(sum(c.frames for c in val))}


def save_resume(out_dir: Path, opt: torch.optim.Optimizer, state: RunState, rng: np.random.Generator,
                 cfg: PretrainConfig) -> None:
    sd = opt.state_dict()
    tensors = {f"state.{i}.{k}": v for i, s in sd["state"].items() for k, v in s.items()}
    tensors["torch_rng"] = torch.get_rng_state()
    save_tensors(out_dir / f"{RESUME_NAME}.safetensors", tensors)
    write_json(out_dir / f"{RESUME_NAME}.json", {
        "step": state.step, "elapsed_s": state.elapsed_s, "curve": state.curve, "config": cfg.to_dict(),
        "param_groups": sd["param_groups"], "numpy_rng": rng.bit_generator.state,
    })


def load_resume(out_dir: Path, opt: torch.optim.Optimizer, rng: np.random.Generator) -> RunState:
    meta = json.loads((out_dir / f"{RESUME_NAME}.json").read_text())
    tensors = load_file(str(out_dir / f"{RESUME_NAME}.safetensors"))
    state: dict[int, dict] = {}
    for key, v in tensors.items():
        if key.startswith("state."):
            _, i, k = key.split(".", 2)
            state.setdefault(int(i), {})[k] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    torch.set_rng_state(tensors["torch_rng"])
    rng.bit_generator.state = meta["numpy_rng"]
    return RunState(step=meta["step"], elapsed_s=meta["elapsed_s"], curve=meta["curve"])


def plot_curve(curve: list[dict], path: Path) -> None:
    """Training and validation losses against step, written atomically as PNG."""
    fig = Figure(figsize=(11, 4))
    ax = fig.subplots(1, 2)
    train = [c for c in curve if "total" in c]
    val = [c for c in curve if "val_total" in c]
    for key in ("total", "cross", "recon_a", "recon_b", "align", "cycle"):
        pts = [(c["step"], c[key]) for c in train if key in c]
        if pts:
            ax[0].plot(*zip(*pts, strict=True), label=key)
    for key in ("val_total", "val_cross"):
        pts = [(c["step"], c[key]) for c in val if key in c]
        if pts:
            ax[0].plot(*zip(*pts, strict=True), "--", label=key)
    ax[0].set(xlabel="step", ylabel="loss (normalised MSE)", yscale="log", title="pretraining losses")
    ax[0].legend(fontsize=8)
    if val:
        ax[1].plot([c["step"] for c in val], [c["val_joint_rmse_deg"] for c in val], label="joint RMSE (deg)")
        ax[1].plot([c["step"] for c in val], [c["val_height_rmse_cm"] for c in val], label="root height RMSE (cm)")
        ax[1].legend(fontsize=8)
    ax[1].set(xlabel="step", title="held-out transfer vs teacher")
    fig.tight_layout()
    save_figure(path, fig)


def pretrain(pairs_dir: Path, out_dir: Path, cfg: PretrainConfig = PretrainConfig(), *, resume: bool = True,
             command: str = "", progress: bool = True) -> Path:
    """Train (or continue) a model on PAIRS_DIR; returns the checkpoint path in OUT_DIR."""
    pairs_dir, out_dir = Path(pairs_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    spec = load_spec()
    train_ids, val_ids = _split(pairs_dir, cfg.holdout)
    clips = load_pairs(pairs_dir, spec, train_ids, cfg.root_noise_stds, cfg.seed, cfg.augment)
    val = load_pairs(pairs_dir, spec, val_ids) if val_ids else []
    sampler = WindowSampler(clips, cfg.window, cfg.noise_prob)
    tiles = WindowSampler(val, cfg.window).tiles(cfg.val_windows) if val else None
    ckpt = out_dir / f"{cfg.name}.safetensors"
    resuming = resume and ckpt.is_file() and (out_dir / f"{RESUME_NAME}.json").is_file()
    if resuming:
        model, _ = load_checkpoint(ckpt)
    else:
        model = IKMR(cfg.model)
        model.set_normalisation(ft.FeatureNorm.fit([c.xa for c in clips], [c.yb for c in clips]))
    model = model.to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    state = load_resume(out_dir, opt, rng) if resuming else RunState()
    ee = EndEffectorFK(device) if cfg.weights.ee else None
    span = torch.as_tensor(spec.upper - spec.lower, dtype=torch.float32, device=device)
    summary = _data_summary(clips, val, pairs_dir)

    def save() -> None:
        extra = {"training": {"config": cfg.to_dict(), "data": summary, "command": command, "steps": state.step,
                              "wall_time_s": round(state.elapsed_s, 1), "device": str(device)},
                 "metrics": next((c for c in reversed(state.curve) if "val_total" in c), {}),
                 "curve": state.curve}
        save_checkpoint(ckpt, model, window=cfg.window, overlap=WindowSpec().overlap, extra=extra)
        save_resume(out_dir, opt, state, rng, cfg)
        plot_curve(state.curve, out_dir / f"{cfg.name}_curve.png")

    bar = tqdm(total=cfg.steps, initial=state.step, disable=not progress, dynamic_ncols=True, desc="pretrain")
    running: dict[str, float] = {}
    while progress_of(state, cfg) < 1.0:
        t0 = time.perf_counter()
        for g in opt.param_groups:
            g["lr"] = learning_rate(progress_of(state, cfg), cfg)
        losses = pretrain_losses(model, to_device(sampler.sample(cfg.batch, rng), device), cfg.weights, ee)
        opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        state.step += 1
        for k, v in losses.items():
            x = v.item()
            running[k] = 0.9 * running.get(k, x) + 0.1 * x
        state.elapsed_s += time.perf_counter() - t0
        bar.update(1)
        if state.step % 10 == 0:
            bar.set_postfix({k: f"{v:.3g}" for k, v in running.items()}, refresh=False)
        if state.step % cfg.val_every == 0 or progress_of(state, cfg) >= 1.0:
            point = {"step": state.step, "time_s": round(state.elapsed_s, 1), **{k: round(v, 6) for k, v in running.items()}}
            if tiles is not None:
                point |= {k: round(v, 6) for k, v in validate(model, tiles, cfg.weights, span).items()}
            state.curve.append(point)
        if state.step % cfg.save_every == 0:
            save()
    bar.close()
    save()
    return ckpt
