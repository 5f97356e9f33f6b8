"""Checkpoints: ``<name>.safetensors`` (weights and normalisation buffers, never pickle) beside a
``<name>.json`` card (architecture, skeletons, window and rate, feature layout and normalisation,
training summary, metrics, version). A card that does not match this code is refused."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from ikmr_cli import __version__, paths
from ikmr_cli.errors import InputError, UsageError
from ikmr_cli.files import atomic, write_text
from ikmr_cli.model import features as ft
from ikmr_cli.model import topology as topo
from ikmr_cli.model.ikmr import ARCHITECTURE, IKMR, IKMRConfig
from ikmr_cli.robot.g1 import DOF_ORDER

CARD_FORMAT = "ikmr-checkpoint-v1"


class CheckpointError(InputError):
    """A checkpoint that cannot be used with this code (one line naming the file and the reason)."""


def card_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


def feature_layout(kind: str = ft.POSITIONS) -> dict:
    """What the code's feature arrays look like; a card must carry exactly this for one of the human
    feature kinds (cards written before the kind was recorded hold rotation features). The decode's
    settings (the anchor's time constant) are the code's, not the card's: older cards that record one
    are read all the same."""
    layout = {"human_dim": ft.HUMAN_DIM, "robot_dim": ft.ROBOT_DIM, "model_fps": ft.MODEL_FPS,
              "robot_joints": list(DOF_ORDER)}
    return layout if kind == ft.ROTATIONS else {**layout, "human_features": kind}


def feature_kind(card: dict) -> str:
    """The human feature kind a checkpoint card was trained on (``features.FEATURE_KINDS``)."""
    return card.get("features", {}).get("human_features", ft.ROTATIONS)


def write_json(path: Path, data: dict) -> None:
    """Atomic JSON write (temp name + rename)."""
    write_text(path, json.dumps(data, indent=1))


def save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Atomic safetensors write."""
    with atomic(path) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp))


def save_checkpoint(path: Path, model: IKMR, *, window: int, overlap: int, extra: dict | None = None) -> Path:
    """Write weights and card; ``extra`` adds training summary, command, metrics, curve."""
    path = Path(path).with_suffix(".safetensors")
    path.parent.mkdir(parents=True, exist_ok=True)
    card = {
        "format": CARD_FORMAT,
        "ikmr_version": __version__,
        "architecture": model.cfg.to_dict(),
        "features": feature_layout(),
        "skeletons": topo.describe(),
        "window": {"length": window, "overlap": overlap, "fps": ft.MODEL_FPS},
        "normalisation": model.normalisation().to_dict(),
        **(extra or {}),
    }
    save_tensors(path, model.state_dict())
    write_json(card_path(path), card)
    return path


def read_card(path: Path) -> dict:
    cpath = card_path(path)
    try:
        return json.loads(cpath.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f"{cpath}: checkpoint card missing") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{cpath}: checkpoint card is not JSON ({exc})") from exc


def check_card(card: dict, path: Path) -> IKMRConfig:
    """The card's config, or CheckpointError saying why the card does not fit this code."""
    where = card_path(path)
    if card.get("format") != CARD_FORMAT:
        raise CheckpointError(f"{where}: card format {card.get('format')!r}, this ikmr reads {CARD_FORMAT!r}")
    arch = card.get("architecture", {})
    if arch.get("architecture") != ARCHITECTURE:
        raise CheckpointError(f"{where}: architecture {arch.get('architecture')!r}, this ikmr has {ARCHITECTURE!r}")
    features = card.get("features", {})
    if any(features.get(k) != v for k, v in feature_layout(feature_kind(card)).items()):
        raise CheckpointError(f"{where}: feature layout differs from this ikmr's (retrain or use a matching version)")
    if card.get("skeletons", {}).get("primal") != topo.describe()["primal"]:
        raise CheckpointError(f"{where}: primal skeleton differs from this ikmr's")
    try:
        return IKMRConfig.from_dict(arch)
    except (KeyError, TypeError) as exc:
        raise CheckpointError(f"{where}: architecture config incomplete ({exc})") from exc


def check_device(device: str) -> None:
    """Raise UsageError (one line) unless ``device`` is usable here: ``cpu``, or ``cuda``/``cuda:N`` with a GPU."""
    try:
        dev = torch.device(device)
    except RuntimeError as exc:
        raise UsageError(f"unknown device {device!r} (use cpu or cuda)") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"device {device!r}: no CUDA GPU is available to torch {torch.__version__} here (use cpu)")
    if dev.type not in ("cpu", "cuda"):
        raise UsageError(f"device {device!r}: only cpu and cuda are supported")


def load_checkpoint(path: Path | str = paths.DEFAULT_CHECKPOINT, device: str | torch.device = "cpu",
                    dtype: torch.dtype = torch.float32) -> tuple[IKMR, dict]:
    """The model (eval mode, on ``device`` in ``dtype``) and its card."""
    path = Path(path).with_suffix(".safetensors")
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    card = read_card(path)
    model = IKMR(check_card(card, path))
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{path}: unreadable weights ({exc})") from exc
    missing, unexpected = set(model.state_dict()) - set(state), set(state) - set(model.state_dict())
    if missing or unexpected:
        raise CheckpointError(f"{path}: weights do not match the card's architecture "
                              f"(missing {sorted(missing)[:3]}, unexpected {sorted(unexpected)[:3]})")
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weight shapes do not match the card ({str(exc).splitlines()[-1].strip()})") from exc
    return model.to(device=device, dtype=dtype).eval(), card


def checkpoint_sha256(path: Path | str = paths.DEFAULT_CHECKPOINT) -> str:
    """SHA-256 of the weights file (the provenance written into every converted trajectory)."""
    digest = hashlib.sha256()
    with open(Path(path).with_suffix(".safetensors"), "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
