"""An untrained, seeded checkpoint (the evaluation code needs weights, not good ones) and two short real clips."""

from __future__ import annotations

import pytest
import torch

from ikmr_cli.evaluate.runner import checkpoint_method, load_clips
from ikmr_cli.model.checkpoint import save_checkpoint
from ikmr_cli.model.ikmr import IKMR

CLIP_IDS = ("amp_humanoid_run_poses", "amp_humanoid_walk_poses")  # 41 and 77 frames at 30 fps


@pytest.fixture(scope="session")
def seeded_method(tmp_path_factory):
    torch.manual_seed(0)
    path = save_checkpoint(tmp_path_factory.mktemp("ckpt") / "seeded.safetensors", IKMR(), window=64, overlap=16)
    return checkpoint_method(path)


@pytest.fixture(scope="session")
def clips(motions_dir):
    return load_clips(motions_dir / "amass_like", CLIP_IDS)


@pytest.fixture(autouse=True)
def _work_in_tmp(tmp_path, monkeypatch):
    """MuJoCo writes MUJOCO_LOG.TXT into the working directory when an untrained model's output makes the
    tracker's simulation unstable: keep it out of the checkout."""
    monkeypatch.chdir(tmp_path)
