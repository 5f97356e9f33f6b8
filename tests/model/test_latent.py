"""Latent correlation analysis: Pearson r of every human clip latent with every robot clip latent."""

from __future__ import annotations

import numpy as np
import torch

from ikmr_cli.model import features as ft
from ikmr_cli.model.features import PairClip
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.model.latent import latent_correlation, pearson, plot_correlation, spread

LATENT = 16  # channels of the stand-in model's latent


class SharedSignal(torch.nn.Module):
    """A stand-in model whose latents are the first LATENT channels of its inputs, (B, LATENT, T): clips
    built to share those channels must correlate on the diagonal and nowhere else."""

    def __init__(self) -> None:
        super().__init__()
        self.anchor = torch.nn.Parameter(torch.zeros(1))  # latents are read at its device and dtype

    def latent_a(self, xa: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        return xa[..., :LATENT].transpose(1, 2)

    def latent_b(self, yb: torch.Tensor) -> torch.Tensor:
        return yb[..., :LATENT].transpose(1, 2)


def _paired_clips(n: int, frames: int = 70) -> list[PairClip]:
    """Clips whose human and robot sides carry the same per-clip signal (plus a little noise each)."""
    rng = np.random.default_rng(0)
    clips = []
    for i in range(n):
        signal = rng.normal(size=LATENT) + rng.normal(size=(frames, LATENT))
        xa = rng.normal(size=(frames, ft.HUMAN_DIM))
        yb = rng.uniform(-1, 1, (frames, ft.ROBOT_DIM))
        xa[:, :LATENT] = signal + 0.05 * rng.normal(size=signal.shape)
        yb[:, :LATENT] = signal + 0.05 * rng.normal(size=signal.shape)
        clips.append(PairClip(f"c{i}", "synth", xa.astype(np.float32), yb.astype(np.float32),
                              np.zeros((22, 3), np.float32)))
    return clips


def _corrcoef(za: np.ndarray, zb: np.ndarray) -> np.ndarray:
    """Human rows against robot rows, by numpy."""
    return np.corrcoef(za, zb)[: len(za), len(za):]


def test_pearson_matches_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 30)), rng.normal(size=(5, 30))
    np.testing.assert_allclose(pearson(a, b), _corrcoef(a, b), atol=1e-12)


def test_paired_clips_correlate_on_the_diagonal_only():
    """The matrix is numpy's r of the clips' time-mean latents (human rows, robot columns); paired clips
    beat every unpaired one, and pairing each human clip with the next clip's robot moves the diagonal."""
    clips, model = _paired_clips(6), SharedSignal()
    report = latent_correlation(model, clips)
    za = np.stack([c.xa[:, :LATENT].mean(0) for c in clips])
    zb = np.stack([c.yb[:, :LATENT].mean(0) for c in clips])
    np.testing.assert_allclose(report.corr, _corrcoef(za, zb), atol=1e-6)
    off = ~np.eye(len(clips), dtype=bool)
    assert np.diag(report.corr).min() > 0.95 > report.corr[off].max()
    assert report.mean_diagonal > report.mean_off_diagonal + 0.8
    shifted = [PairClip(a.id, a.kind, a.xa, b.yb, a.sa) for a, b in zip(clips, clips[1:] + clips[:1], strict=True)]
    moved = latent_correlation(model, shifted)
    np.testing.assert_allclose(np.diag(moved.corr), np.diag(np.roll(report.corr, -1, axis=1)), atol=1e-6)
    assert moved.mean_diagonal < report.mean_diagonal - 0.8


def test_latent_correlation_of_the_model_and_png(tmp_path):
    """With the real network: each clip's latents are E_A(x_a, s_a) and E_B(y_b) averaged over time."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    clips = [PairClip(f"c{i}", "synth", rng.normal(size=(70, ft.HUMAN_DIM)).astype(np.float32),
                      rng.uniform(-1, 1, (70, ft.ROBOT_DIM)).astype(np.float32),
                      (rng.normal(size=(22, 3)) * 0.1).astype(np.float32)) for i in range(4)]
    model = IKMR().eval()
    report = latent_correlation(model, clips)
    with torch.no_grad():
        za = np.stack([model.latent_a(torch.from_numpy(c.xa)[None], torch.from_numpy(c.sa)[None])[0].mean(-1).numpy()
                       for c in clips])
        zb = np.stack([model.latent_b(torch.from_numpy(c.yb)[None])[0].mean(-1).numpy() for c in clips])
    np.testing.assert_allclose(report.corr, _corrcoef(za, zb), atol=1e-5)
    assert "mean off-diagonal" in report.summary()
    plot_correlation(report, tmp_path / "corr.png")
    assert (tmp_path / "corr.png").read_bytes()[:4] == b"\x89PNG"


def test_spread():
    assert spread(list("abcdef"), 3) == ["a", "c", "f"] or spread(list("abcdef"), 3) == ["a", "d", "f"]
    assert spread(list("ab"), 5) == ["a", "b"]
