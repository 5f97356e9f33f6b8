from __future__ import annotations

import json

import pytest
import torch

from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import CheckpointError, checkpoint_sha256, load_checkpoint, save_checkpoint
from ikmr_cli.model.ikmr import IKMR, IKMRConfig


def _saved(tmp_path, cfg=IKMRConfig()):
    torch.manual_seed(0)
    model = IKMR(cfg)
    norm = ft.FeatureNorm.identity()
    norm.mean_a[:] = 0.5
    model.set_normalisation(norm)
    return model, save_checkpoint(tmp_path / "m.safetensors", model, window=64, overlap=16,
                                  extra={"metrics": {"x": 1.0}})


def test_round_trip(tmp_path):
    model, path = _saved(tmp_path, IKMRConfig(native_width=6))
    loaded, card = load_checkpoint(path)
    assert card["metrics"] == {"x": 1.0} and card["window"]["length"] == 64
    assert loaded.cfg.native_width == 6
    xa, sa = torch.randn(2, 64, ft.HUMAN_DIM), torch.randn(2, 22, 3) * 0.1
    with torch.no_grad():
        assert torch.allclose(loaded.transfer(xa, sa), model.eval().transfer(xa, sa), atol=1e-5)
    assert float(loaded.mean_a[0]) == 0.5
    assert len(checkpoint_sha256(path)) == 64
    bf, _ = load_checkpoint(path, dtype=torch.bfloat16)
    assert next(bf.parameters()).dtype == torch.bfloat16


@pytest.mark.parametrize(("key", "value", "message"), [
    ("format", "ikmr-checkpoint-v0", "card format"),
    ("architecture", {"architecture": "other-net"}, "architecture"),
    ("features", {"human_dim": 1}, "feature layout"),
])
def test_mismatched_card_is_refused(tmp_path, key, value, message):
    _, path = _saved(tmp_path)
    card_file = path.with_suffix(".json")
    card = json.loads(card_file.read_text())
    card[key] = value
    card_file.write_text(json.dumps(card))
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_weights_of_another_size_are_refused(tmp_path):
    _, path = _saved(tmp_path)
    card_file = path.with_suffix(".json")
    card = json.loads(card_file.read_text())
    card["architecture"]["native_width"] = 4
    card_file.write_text(json.dumps(card))
    with pytest.raises(CheckpointError, match="m.safetensors"):
        load_checkpoint(path)


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nope.safetensors")
