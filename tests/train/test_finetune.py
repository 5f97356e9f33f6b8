from __future__ import annotations

import json

import pytest
import torch
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.model.checkpoint import checkpoint_sha256, load_checkpoint
from ikmr_cli.physics.curate import FilterCuration
from ikmr_cli.physics.filter import FilterConfig
from ikmr_cli.train.finetune import FinetuneConfig, FinetuneError, finetune, read_pair_human
from ikmr_cli.train.pretrain import PretrainConfig, pretrain

KEEP_ALL = FilterCuration(residual_bw_mean=1e9, deviation_cm_mean=1e9)
# A 3-step model's references are far from anything a robot does: let the filter follow them however far.
FOLLOW_ANY = FilterConfig(max_base_offset=1e9, max_base_turn=1e9)
FAST = dict(batch=8, save_every=1000, device="cpu", thresholds=KEEP_ALL, filter=FOLLOW_ANY)


@pytest.fixture(scope="module")
def parent(tiny_pairs, tmp_path_factory):
    cfg = PretrainConfig(steps=3, batch=8, val_every=100, save_every=1000, holdout=("clip09",), device="cpu")
    return pretrain(tiny_pairs, tmp_path_factory.mktemp("pre"), cfg, progress=False)


@pytest.fixture(scope="module")
def run(parent, tiny_pairs, tmp_path_factory):
    out = tmp_path_factory.mktemp("ft")
    result = finetune(parent, tiny_pairs, out, FinetuneConfig(steps=6, **FAST), command="test", progress=False)
    return out, result


def _state(path):
    return load_checkpoint(path)[0].state_dict()


def test_finetune_freezes_the_encoder_and_trains_decoder_b(parent, run):
    out, result = run
    before, after = _state(parent), _state(result.checkpoint)
    assert set(before) == set(after)
    for key in before:
        if key.startswith("dec_b."):
            continue
        assert torch.equal(before[key], after[key]), key  # E_A (and E_B, D_A, buffers) untouched
    changed = [k for k in before if k.startswith("dec_b.") and not torch.equal(before[k], after[k])]
    assert changed and any(k.startswith("dec_b.conv") for k in changed)


def test_card_names_its_parent_and_the_curation(parent, run):
    out, result = run
    card = json.loads(result.checkpoint.with_suffix(".json").read_text())
    fine = card["finetune"]
    assert fine["parent_sha256"] == checkpoint_sha256(parent)
    assert fine["steps"] == 6 and fine["command"] == "test"
    # the parent's held-out clip is never retargeted, filtered or trained on
    assert fine["data"]["heldout_clips"] == ["clip09"] and not (out / "reference" / "clip09.npz").exists()
    assert fine["curation"]["kept"] == [r["id"] for r in result.curation.kept] and len(fine["curation"]["kept"]) == 9
    assert card["training"]["steps"] == 3  # the pretraining provenance is kept
    assert {"cross", "ee", "total"} <= set(card["metrics"])
    assert len(list((out / "filtered").glob("clip*.npz"))) == 9 and (out / "filtered" / "curated.jsonl").is_file()


def test_resume_continues_and_skips_finished_stages(parent, tiny_pairs, run):
    out, _ = run
    again = finetune(parent, tiny_pairs, out, FinetuneConfig(steps=8, **FAST), progress=False)
    assert again.references_written == 0 and again.filtering.skipped == 9 and not again.filtering.records
    card = json.loads(again.checkpoint.with_suffix(".json").read_text())
    assert card["finetune"]["steps"] == 8 and card["curve"][-1]["step"] == 8


def test_curation_that_keeps_nothing_is_reported(parent, tiny_pairs, run):
    out, _ = run
    strict = FinetuneConfig(steps=1, **{**FAST, "thresholds": FilterCuration(0.0, 0.0)})
    with pytest.raises(FinetuneError, match=r"curated.jsonl: no clip passed curation \(curated: 0 kept, 9 dropped"):
        finetune(parent, tiny_pairs, out, strict, progress=False)


def test_another_parent_is_refused(tiny_pairs, run, tmp_path):
    out, result = run
    with pytest.raises(FinetuneError, match="another checkpoint"):
        finetune(result.checkpoint, tiny_pairs, out, FinetuneConfig(steps=1, **FAST), progress=False)


def test_pair_human_side(tiny_pairs):
    human = read_pair_human(tiny_pairs / "clip00.npz")
    assert human.fps == 30.0 and human.quats.shape == (human.num_frames, 22, 4) and human.offsets.shape == (22, 3)


def test_cli_errors_name_the_file(tmp_path, tiny_pairs):
    res = CliRunner().invoke(app, ["finetune", str(tmp_path / "none.safetensors"), str(tiny_pairs), str(tmp_path / "o")])
    assert res.exit_code == 2 and "none.safetensors: checkpoint not found" in res.output


def test_cli_reports_the_curation_and_writes_the_checkpoint(parent, tiny_pairs, run):
    out, _ = run
    loose = [f"--{k}" for k in ("residual-bw-mean", "deviation-cm-mean")]
    args = ["finetune", str(parent), str(tiny_pairs), str(out), "--steps", "9", "--batch", "8", "--device", "cpu"]
    res = CliRunner().invoke(app, args + [x for flag in loose for x in (flag, "1e9")])
    assert res.exit_code == 0, res.output
    assert "curated: 9 kept, 0 dropped" in res.output and "ikmr_g1_finetune.safetensors" in res.output
    res = CliRunner().invoke(app, args + ["--deviation-cm-mean", "0"])
    assert res.exit_code == 1 and "dropped clip00: deviation_cm_mean" not in res.output
    assert "error:" in res.output and "deviation_cm_mean 9" in res.output
