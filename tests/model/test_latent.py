from __future__ import annotations

import numpy as np
import torch

from ikmr_cli.model import features as ft
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.model.latent import latent_correlation, pearson, plot_correlation, spread
from ikmr_cli.train.dataset import PairClip


def test_pearson_matches_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 30)), rng.normal(size=(5, 30))
    np.testing.assert_allclose(pearson(a, b), np.corrcoef(a, b)[:5, 5:], atol=1e-12)


def test_latent_correlation_and_png(tmp_path):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    clips = [PairClip(f"c{i}", "synth", rng.normal(size=(70, ft.HUMAN_DIM)).astype(np.float32),
                      rng.uniform(-1, 1, (70, ft.ROBOT_DIM)).astype(np.float32),
                      (rng.normal(size=(22, 3)) * 0.1).astype(np.float32)) for i in range(4)]
    report = latent_correlation(IKMR().eval(), clips)
    assert report.corr.shape == (4, 4) and np.all(np.abs(report.corr) <= 1 + 1e-9)
    assert report.max >= report.mean_diagonal
    assert "mean off-diagonal" in report.summary()
    plot_correlation(report, tmp_path / "corr.png")
    assert (tmp_path / "corr.png").read_bytes()[:4] == b"\x89PNG"


def test_spread():
    assert spread(list("abcdef"), 3) == ["a", "c", "f"] or spread(list("abcdef"), 3) == ["a", "d", "f"]
    assert spread(list("ab"), 5) == ["a", "b"]
