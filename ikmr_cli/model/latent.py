"""Topology feature analysis (paper, "Topology Feature Analysis"): Pearson correlation between the
human and robot latents of N paired clips, one latent vector per clip (the time mean of the
flattened latent). Paired clips should correlate on the diagonal and not elsewhere."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure

from ikmr_cli.errors import InputError
from ikmr_cli.files import save_figure
from ikmr_cli.model.features import PairClip
from ikmr_cli.model.ikmr import IKMR


@dataclass(frozen=True)
class LatentReport:
    """Correlation matrix (rows: human clips, columns: robot clips) and its summary figures."""

    ids: list[str]
    corr: np.ndarray  # (N, N)

    @property
    def max(self) -> float:
        return float(self.corr.max())

    @property
    def mean_diagonal(self) -> float:
        return float(np.diag(self.corr).mean())

    @property
    def mean_off_diagonal(self) -> float:
        n = len(self.corr)
        return float(self.corr[~np.eye(n, dtype=bool)].mean()) if n > 1 else float("nan")

    def summary(self) -> str:
        return (f"{len(self.ids)} clips: max {self.max:.4f}, mean diagonal {self.mean_diagonal:.4f}, "
                f"mean off-diagonal {self.mean_off_diagonal:.4f}")


@torch.no_grad()
def clip_latents(model: IKMR, clip: PairClip) -> tuple[np.ndarray, np.ndarray]:
    """Time-mean latent vectors (human, robot) of one whole clip, flattened per time step."""
    p = next(model.parameters())
    xa = torch.as_tensor(clip.xa, device=p.device, dtype=p.dtype)[None]
    yb = torch.as_tensor(clip.yb, device=p.device, dtype=p.dtype)[None]
    sa = torch.as_tensor(clip.sa, device=p.device, dtype=p.dtype)[None]
    za, zb = model.latent_a(xa, sa), model.latent_b(yb)
    return za.mean(-1)[0].double().cpu().numpy(), zb.mean(-1)[0].double().cpu().numpy()


def pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, N) Pearson correlation between the rows of a (N, D) and the rows of b (N, D)."""
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    a /= np.linalg.norm(a, axis=1, keepdims=True).clip(min=1e-12)
    b /= np.linalg.norm(b, axis=1, keepdims=True).clip(min=1e-12)
    return a @ b.T


def latent_correlation(model: IKMR, clips: list[PairClip]) -> LatentReport:
    """Correlation of every human clip latent with every robot clip latent."""
    if len(clips) < 2:
        raise InputError("latent analysis needs at least 2 paired clips")
    za, zb = zip(*(clip_latents(model, c) for c in clips), strict=True)
    return LatentReport(ids=[c.id for c in clips], corr=pearson(np.stack(za), np.stack(zb)))


def spread(ids: list[str], n: int) -> list[str]:
    """``n`` clip ids spread evenly over the list (the index order mixes motion kinds)."""
    if len(ids) <= n:
        return list(ids)
    return [ids[i] for i in np.linspace(0, len(ids) - 1, n).round().astype(int)]


def plot_correlation(report: LatentReport, path: Path) -> None:
    """The matrix as a PNG heat map (written atomically)."""
    n = len(report.ids)
    fig = Figure(figsize=(3 + 0.3 * n, 2.5 + 0.3 * n))
    ax = fig.subplots()
    im = ax.imshow(report.corr, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    ax.set_xticks(range(n), report.ids, rotation=90, fontsize=6)
    ax.set_yticks(range(n), report.ids, fontsize=6)
    ax.set(xlabel="robot latent (E_B)", ylabel="human latent (E_A)", title=report.summary().replace(": ", ":\n"))
    ax.title.set_fontsize(8)
    fig.colorbar(im, ax=ax, label="Pearson r")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(path, fig, dpi=120)
