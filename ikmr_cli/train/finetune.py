"""Physics-informed finetuning (paper, "Physics-Informed Finetuning", eqs. 11-12).

1. The pretrained model retargets the human side of every training pair (``pipeline.infer.retarget_clips``:
   windows, overlap blend, decode, limits, ground, as ``convert``) -> ``OUT_DIR/reference/<id>.npz``.
2. The dynamics filter makes each reference physically consistent (``physics.filter_dataset``, parallel,
   resumable) -> ``OUT_DIR/filtered/<id>.npz``: the trajectory the floor and the motors can produce,
   closest to the reference, with the residual it still needed and how far it moved. (The PD tracker of
   ``ikmr track`` has no balance control, so its outputs differ from the references by its assist's
   pelvis correction and by PD lag rather than by physics: finetuning on them made every figure worse.)
3. Curation (``physics.curate.FilterCuration``) drops the clips the filter lost (they fell) or that still
   needed support from nowhere, or that it moved far.
4. E_A (and everything but D_B) is frozen; D_B is finetuned on the curated filtered targets with the
   reconstruction of the filtered robot features from z_A plus the hand/foot forward-kinematics term
   (``train.losses``: ``cross`` + ``ee``), L = L_recon + lambda_ee L_ee.

Every stage skips what an earlier run finished; the optimisation resumes from ``OUT_DIR``'s last save.
The result is a checkpoint in the usual format whose card names its parent (sha256) and the curation.
"""

from __future__ import annotations

import fnmatch
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ikmr_cli import __version__
from ikmr_cli.errors import Failed, InputError
from ikmr_cli.files import open_npz
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.io.native import read_native, write_native
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import (
    checkpoint_sha256,
    feature_kind,
    load_checkpoint,
    save_checkpoint,
    write_json,
)
from ikmr_cli.model.features import PairClip
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.parallel import IndexedRun
from ikmr_cli.physics.curate import CURATED, Curation, FilterCuration, curate_dir
from ikmr_cli.physics.filter import FilterConfig
from ikmr_cli.physics.filter_dataset import INDEX as FILTER_INDEX
from ikmr_cli.physics.filter_dataset import filter_paths
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.train.dataset import (
    PAIR_KEYS,
    PairsError,
    WindowSampler,
    checked_array,
    load_pair,
    read_index,
)
from ikmr_cli.train.losses import EndEffectorFK, LossWeights, pretrain_losses
from ikmr_cli.train.pretrain import (
    RESUME_NAME,
    RunState,
    learning_rate,
    load_resume,
    plot_curve,
    progress_of,
    resolve_device,
    save_resume,
    to_device,
)

REFERENCE_DIR, FILTERED_DIR = "reference", "filtered"


class FinetuneError(InputError):
    """Finetuning cannot go on (one line naming the file or folder and the reason)."""


class NothingCurated(FinetuneError, Failed):
    """Every training clip failed curation: the thresholds judged them all (exit code 1, not 2)."""


@dataclass(frozen=True)
class FinetuneConfig:
    """Everything a finetuning run depends on; stored in the card and the resume state."""

    name: str = "ikmr_g1_finetune"
    steps: int = 1500
    minutes: float | None = None
    batch: int = 64
    lr: float = 3e-4  # the pretraining schedule's shape (warm-up, cosine) at a lower base rate
    weight_decay: float = 1e-4
    ee: float = 10.0  # lambda_ee: weight of the hand/foot FK term (m^2) against the normalised recon MSE
    seed: int = 0
    save_every: int = 250
    workers: int = 1  # filter processes
    holdout: tuple[str, ...] = ()  # never used (added to the parent's held-out clips)
    device: str = "auto"
    filter: FilterConfig = field(default_factory=FilterConfig)
    thresholds: FilterCuration = field(default_factory=FilterCuration)

    def weights(self) -> LossWeights:
        return LossWeights(recon_a=0.0, recon_b=0.0, align=0.0, cycle=0.0, cross=1.0, ee=self.ee)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["holdout"] = list(self.holdout)
        return d


@dataclass
class FinetuneResult:
    checkpoint: Path
    filtering: IndexedRun
    curation: Curation
    references_written: int


def read_pair_human(path: Path) -> HumanMotion:
    """The human side of one pair npz (never unpickling) as a HumanMotion at the pair's rate."""
    with open_npz(path, PairsError) as data:
        a = {k: checked_array(path, data, k, PAIR_KEYS[k]) for k in ("fps", "human_quats", "human_root_pos",
                                                              "human_offsets")}
        source = str(data["source"]) if "source" in data else str(path)
    return HumanMotion(fps=float(a["fps"]), root_pos=a["human_root_pos"], quats=a["human_quats"],
                       offsets=a["human_offsets"], source=source)


def write_references(model: IKMR, card: dict, pairs_dir: Path, ids: list[str], ref_dir: Path,
                     parent_sha: str, kin: G1Kinematics, chunk: int = 32, progress: bool = True) -> int:
    """Stage 1: the model's output for every pair id without a reference file yet; returns how many written."""
    ref_dir.mkdir(parents=True, exist_ok=True)
    todo = [i for i in ids if not (ref_dir / f"{i}.npz").is_file()]
    with tqdm(total=len(todo), desc="reference", unit="clip", disable=not progress, dynamic_ncols=True) as bar:
        for start in range(0, len(todo), chunk):
            part = todo[start:start + chunk]
            humans = [read_pair_human(pairs_dir / f"{i}.npz") for i in part]
            for cid, human, robot in zip(part, humans, (r.motion for r in retarget_clips(model, card, humans, kin)), strict=True):
                prov = {"source": human.source, "ikmr_version": __version__, "checkpoint_sha256": parent_sha}
                write_native(ref_dir / f"{cid}.npz", robot, provenance=prov, kin=kin)
                bar.update()
    return len(todo)


def curated_clips(pairs_dir: Path, sim_dir: Path, curation: Curation, kinds: dict[str, str],
                  kin: G1Kinematics) -> list[PairClip]:
    """Human features of each kept pair beside the features of its filtered trajectory (the target)."""
    clips = []
    for record in curation.kept:
        cid = str(record["id"])
        pair = load_pair(pairs_dir / f"{cid}.npz", kin.spec, cid, kinds.get(cid, ""))[0]
        sim, _ = read_native(sim_dir / record["file"])
        yb = ft.robot_features(sim, kin.spec)
        if len(yb) != pair.frames:
            raise FinetuneError(f"{sim_dir / record['file']}: {len(yb)} frames, its pair has {pair.frames}")
        clips.append(PairClip(id=cid, kind=pair.kind, xa=pair.xa, yb=yb, sa=pair.sa))
    return clips


def freeze_all_but_decoder_b(model: IKMR) -> list[torch.nn.Parameter]:
    """E_A, E_B and D_A frozen; returns D_B's parameters (the only ones trained)."""
    model.requires_grad_(False)
    model.dec_b.requires_grad_(True)
    return list(model.dec_b.parameters())


def _check_parent(out_dir: Path, parent_sha: str) -> None:
    """An OUT_DIR belongs to one parent checkpoint: refuse to mix stages of two."""
    marker = out_dir / "parent.json"
    if marker.is_file():
        recorded = json.loads(marker.read_text()).get("parent_sha256")
        if recorded != parent_sha:
            raise FinetuneError(f"{out_dir}: holds a finetuning run of another checkpoint (sha256 "
                                f"{str(recorded)[:12]}...); use a new OUT_DIR")
    else:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(marker, {"parent_sha256": parent_sha})


def _curation_dict(curation: Curation, cfg: FinetuneConfig) -> dict:
    return {"summary": curation.summary(), "thresholds": asdict(cfg.thresholds),
            "kept": [r["id"] for r in curation.kept],
            "dropped": [{"id": r["id"], "reasons": why} for r, why in curation.dropped],
            "reason_counts": dict(curation.reason_counts())}


def finetune(checkpoint: Path | str, pairs_dir: Path | str, out_dir: Path | str,
             cfg: FinetuneConfig = FinetuneConfig(), *, resume: bool = True, command: str = "",
             progress: bool = True) -> FinetuneResult:
    """Run (or continue) every stage; returns the finetuned checkpoint and what tracking/curation did."""
    parent, pairs_dir, out_dir = Path(checkpoint).with_suffix(".safetensors"), Path(pairs_dir), Path(out_dir)
    model, card = load_checkpoint(parent)
    parent_sha = checkpoint_sha256(parent)
    _check_parent(out_dir, parent_sha)
    if feature_kind(card) != ft.POSITIONS:
        raise FinetuneError(f"{parent}: trained on {feature_kind(card)} human features; finetuning reads "
                            f"{ft.POSITIONS} pairs (finetune a checkpoint trained since, or retrain)")
    heldout = (*cfg.holdout, *card.get("training", {}).get("data", {}).get("heldout_clips", []))
    index = read_index(pairs_dir)
    ids = [str(e["id"]) for e in index if not any(fnmatch.fnmatchcase(str(e["id"]), p) for p in heldout)]
    if not ids:
        raise FinetuneError(f"{pairs_dir}: no training clips left after the held-out list")
    kin = G1Kinematics()
    written = write_references(model, card, pairs_dir, ids, out_dir / REFERENCE_DIR, parent_sha, kin,
                               progress=progress)
    filtering = filter_paths(out_dir / REFERENCE_DIR, out_dir / FILTERED_DIR, workers=cfg.workers, cfg=cfg.filter,
                             progress=progress)
    curation = curate_dir(out_dir / FILTERED_DIR, cfg.thresholds, index=FILTER_INDEX)
    training = set(ids)
    curation.kept = [r for r in curation.kept if str(r["id"]) in training]
    if not curation.kept:
        raise NothingCurated(f"{out_dir / FILTERED_DIR / CURATED}: no clip passed curation ({curation.summary()}); "
                            "loosen the thresholds")
    kinds = {str(e["id"]): str(e.get("kind", "")) for e in index}
    clips = curated_clips(pairs_dir, out_dir / FILTERED_DIR, curation, kinds, kin)
    ckpt = _train(model, card, clips, out_dir, cfg, resume=resume, progress=progress, extra={
        "parent": str(parent), "parent_sha256": parent_sha, "command": command,
        "curation": _curation_dict(curation, cfg),
        "filtering": {"clips": len(curation.kept) + len(curation.dropped) + len(filtering.failed),
                      "lost": [f"{p}: {why}" for p, why in filtering.failed]},
        "data": {"pairs_dir": str(pairs_dir), "clips": len(clips), "frames": int(sum(c.frames for c in clips)),
                 "heldout_clips": sorted(heldout)},
    })
    return FinetuneResult(ckpt, filtering, curation, written)


def _train(model: IKMR, card: dict, clips: list[PairClip], out_dir: Path, cfg: FinetuneConfig, *, resume: bool,
           progress: bool, extra: dict) -> Path:
    """Stage 4: the D_B-only optimisation, resumable, checkpoint saved every ``save_every`` steps."""
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    ckpt = out_dir / f"{cfg.name}.safetensors"
    resuming = resume and ckpt.is_file() and (out_dir / f"{RESUME_NAME}.json").is_file()
    if resuming:
        model, _ = load_checkpoint(ckpt)
    model = model.to(device).train()
    opt = torch.optim.AdamW(freeze_all_but_decoder_b(model), lr=cfg.lr, weight_decay=cfg.weight_decay)
    state = load_resume(out_dir, opt, rng) if resuming else RunState()
    window = int(card["window"]["length"])
    sampler = WindowSampler(clips, window)
    weights, ee = cfg.weights(), EndEffectorFK(device)
    running: dict[str, float] = {}

    def save() -> None:
        info = {**extra, "config": cfg.to_dict(), "steps": state.step, "wall_time_s": round(state.elapsed_s, 1),
                "device": str(device)}
        save_checkpoint(ckpt, model, window=window, overlap=int(card["window"]["overlap"]), extra={
            "training": card.get("training", {}), "finetune": info,
            "metrics": state.curve[-1] if state.curve else {}, "curve": state.curve})
        save_resume(out_dir, opt, state, rng, cfg)
        plot_curve(state.curve, out_dir / f"{cfg.name}_curve.png")

    bar = tqdm(total=cfg.steps, initial=state.step, disable=not progress, dynamic_ncols=True, desc="finetune")
    while progress_of(state, cfg) < 1.0:
        t0 = time.perf_counter()
        for g in opt.param_groups:
            g["lr"] = learning_rate(progress_of(state, cfg), cfg)
        losses = pretrain_losses(model, to_device(sampler.sample(cfg.batch, rng), device), weights, ee)
        opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.dec_b.parameters(), 1.0)
        opt.step()
        state.step += 1
        for k, v in losses.items():
            running[k] = 0.9 * running.get(k, v.item()) + 0.1 * v.item()
        state.elapsed_s += time.perf_counter() - t0
        bar.update(1)
        if state.step % 10 == 0 or progress_of(state, cfg) >= 1.0:
            bar.set_postfix({k: f"{v:.3g}" for k, v in running.items()}, refresh=False)
            state.curve.append({"step": state.step, "time_s": round(state.elapsed_s, 1),
                                **{k: round(v, 6) for k, v in running.items()}})
        if state.step % cfg.save_every == 0:
            save()
    bar.close()
    save()
    return ckpt
