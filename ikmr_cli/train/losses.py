"""Pretraining objective (paper eqs. 5-8) plus the direct transfer term and an optional FK term.

All terms are mean squared errors in normalised feature space (latents as they are). Every term has a
weight in ``LossWeights``; a weight of 0 switches the term off (and skips its computation), which is
how the ablation is run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from ikmr_cli.model import features as ft
from ikmr_cli.model.ikmr import IKMR
from ikmr_cli.robot.fk import G1Kinematics

# The end-effector term runs the G1's FK (and its backward pass) on every EE_STRIDE-th frame of a
# window: on a CPU, FK on every frame made a training step ~4x slower, and neighbouring frames add little.
EE_STRIDE = 4


@dataclass(frozen=True)
class LossWeights:
    """Weights of the pretraining terms (0 disables a term)."""

    recon_a: float = 1.0  # eq. 6, human reconstruction D_A(E_A(a))
    recon_b: float = 1.0  # eq. 6, robot reconstruction D_B(E_B(b))
    align: float = 0.5  # eq. 5, ||E_A(a) - E_B(b)||^2 of paired windows
    cycle: float = 0.1  # eq. 7, ||E_A(D_A(z_A)) - z_A||^2
    cross: float = 2.0  # direct transfer ||D_B(E_A(a)) - b||^2: what convert uses
    ee: float = 10.0  # end-effector FK term on the transfer (hands and feet, pelvis frame), metres^2 (docs/model.md)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Batch:
    """Paired windows: raw features (B, T, C) and human offsets (B, 22, 3)."""

    xa: torch.Tensor
    yb: torch.Tensor
    sa: torch.Tensor


class EndEffectorFK:
    """Hand and foot positions in the pelvis frame from normalised robot joint channels (torch FK)."""

    BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link")

    def __init__(self, device: torch.device | str = "cpu"):
        self.kin = G1Kinematics(device=device)
        self.index = [self.kin.body_index(b) for b in self.BODIES]
        self.lower, self.upper = self.kin.tensor(self.kin.spec.lower), self.kin.tensor(self.kin.spec.upper)

    def __call__(self, u: torch.Tensor) -> torch.Tensor:
        """u (B, 29, T) in [-1, 1] -> (B, T, 4, 3)."""
        dof = self.lower + 0.5 * (u.transpose(1, 2) + 1.0) * (self.upper - self.lower)
        zeros = dof.new_zeros(*dof.shape[:-1], 3)
        ident = torch.cat([dof.new_ones(*dof.shape[:-1], 1), zeros], dim=-1)
        pos, _ = self.kin.forward(zeros, ident, dof)
        return pos[..., self.index, :]


def pretrain_losses(model: IKMR, batch: Batch, w: LossWeights, ee: EndEffectorFK | None = None
                    ) -> dict[str, torch.Tensor]:
    """Every enabled term and their weighted sum (``total``)."""
    xa, yb = model.norm_a(batch.xa), model.norm_b(batch.yb)
    frames = xa.shape[-1]
    za = model.encode_a(xa, batch.sa)
    out: dict[str, torch.Tensor] = {}
    if w.recon_a or w.cycle:
        xa_rec = model.decode_a(za, batch.sa, frames)
        out["recon_a"] = F.mse_loss(xa_rec, xa)
        if w.cycle:
            out["cycle"] = F.mse_loss(model.encode_a(xa_rec, batch.sa), za)
    if w.recon_b or w.align:
        zb = model.encode_b(yb)
        if w.recon_b:
            out["recon_b"] = F.mse_loss(model.decode_b(zb, frames), yb)
        if w.align:
            out["align"] = F.mse_loss(za, zb)
    if w.cross or w.ee:
        yb_hat = model.decode_b(za, frames)
        out["cross"] = F.mse_loss(yb_hat, yb)
        if w.ee and ee is not None:
            sub = slice(None, None, EE_STRIDE)
            out["ee"] = F.mse_loss(ee(yb_hat[:, ft.R_DOF, sub]), ee(yb[:, ft.R_DOF, sub]))
    weights = w.to_dict()
    out["total"] = sum(weights[k] * v for k, v in out.items())
    return out
