"""The IKMR dual autoencoder: encoders E_A (human), E_B (G1) onto the shared primal skeleton and
decoders D_A, D_B back; the transfer is D_B(E_A(x_a, S_A), S_B).

Each encoder: graph conv on its own skeleton (stride 2 in time), skeleton pooling to the primal
skeleton, graph conv there (stride 2): the latent is (B, 15 * latent_width, T / 4). Each decoder
mirrors it: upsampling graph conv (transposed, x2 in time) on the primal skeleton, unpooling, and an
upsampling graph conv on its own skeleton. Inputs and outputs are raw feature arrays
(``features.py``); the per-channel normalisation of the training set lives in buffers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ikmr_cli.model import features as ft
from ikmr_cli.model import topology as topo
from ikmr_cli.model.graph import Skeleton, SkeletonConv, SkeletonPool, SkeletonUnpool, uniform_nodes

ARCHITECTURE = "ikmr-skelconv-v1"
# Windows per pass of ``transfer`` on a CPU: a batch's activations stay in cache in passes of this size
# (on the 2-core development machine 350k frames/s at 128 windows a pass against 165k at 4096 in one).
CPU_CHUNK = 128


@dataclass(frozen=True)
class IKMRConfig:
    """Network size: channels per node at each level, temporal kernel, graph reach (edges)."""

    native_width: int = 8  # channels per node on the human / robot skeleton
    primal_width: int = 12  # decoder channels per node on the primal skeleton
    latent_width: int = 16  # latent channels per primal node
    kernel: int = 5  # encoder temporal kernel (the decoder's upsampling kernels are 4)
    reach: int = 2
    negative_slope: float = 0.2

    def to_dict(self) -> dict:
        return {"architecture": ARCHITECTURE, **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> IKMRConfig:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


class Encoder(nn.Module):
    """Features on one skeleton (B, C, T) + offsets (B, N, 3) -> latent on the primal skeleton."""

    def __init__(self, skel: Skeleton, channel_nodes: np.ndarray, groups: list[int], cfg: IKMRConfig):
        super().__init__()
        p = topo.PRIMAL.size
        self.conv1 = SkeletonConv(skel, channel_nodes, uniform_nodes(skel.size, cfg.native_width),
                                  kernel=cfg.kernel, stride=2, reach=cfg.reach)
        self.pool = SkeletonPool(groups, p)
        self.conv2 = SkeletonConv(topo.PRIMAL, uniform_nodes(p, cfg.native_width),
                                  uniform_nodes(p, cfg.latent_width), kernel=cfg.kernel, stride=2, reach=cfg.reach)
        self.slope = cfg.negative_slope

    def forward(self, x: torch.Tensor, static: torch.Tensor) -> torch.Tensor:
        h = F.leaky_relu(self.conv1(x, static), self.slope)
        return self.conv2(self.pool(h), self.pool.pool_static(static))


class Decoder(nn.Module):
    """Latent on the primal skeleton + offsets (B, N, 3) -> features on one skeleton (B, C, frames)."""

    def __init__(self, skel: Skeleton, channel_nodes: np.ndarray, groups: list[int], cfg: IKMRConfig):
        super().__init__()
        p = topo.PRIMAL.size
        self.conv1 = SkeletonConv(topo.PRIMAL, uniform_nodes(p, cfg.latent_width),
                                  uniform_nodes(p, cfg.primal_width), kernel=4, reach=cfg.reach, upsample=True)
        self.pool = SkeletonPool(groups, p)
        self.unpool = SkeletonUnpool(groups)
        self.conv2 = SkeletonConv(skel, uniform_nodes(skel.size, cfg.primal_width), channel_nodes,
                                  kernel=4, reach=cfg.reach, upsample=True)
        self.slope = cfg.negative_slope

    def forward(self, z: torch.Tensor, static: torch.Tensor, frames: int) -> torch.Tensor:
        h = F.leaky_relu(self.conv1(z, self.pool.pool_static(static)), self.slope)[..., : (frames + 1) // 2]
        return self.conv2(self.unpool(h, topo.PRIMAL.size), static)[..., :frames]


class IKMR(nn.Module):
    """Human (A) and G1 (B) autoencoders sharing the primal latent space."""

    def __init__(self, cfg: IKMRConfig = IKMRConfig()):
        super().__init__()
        self.cfg = cfg
        ha, rb = topo.human_channel_nodes(), topo.robot_channel_nodes()
        self.enc_a = Encoder(topo.HUMAN, ha, topo.human_groups(), cfg)
        self.enc_b = Encoder(topo.ROBOT, rb, topo.robot_groups(), cfg)
        self.dec_a = Decoder(topo.HUMAN, ha, topo.human_groups(), cfg)
        self.dec_b = Decoder(topo.ROBOT, rb, topo.robot_groups(), cfg)
        self.register_buffer("static_b", torch.as_tensor(topo.robot_static()))
        self.register_buffer("mean_a", torch.zeros(ft.HUMAN_DIM))
        self.register_buffer("std_a", torch.ones(ft.HUMAN_DIM))
        self.register_buffer("mean_b", torch.zeros(ft.ROBOT_DIM))
        self.register_buffer("std_b", torch.ones(ft.ROBOT_DIM))

    def set_normalisation(self, norm: ft.FeatureNorm) -> None:
        for name in ("mean_a", "std_a", "mean_b", "std_b"):
            getattr(self, name).copy_(torch.as_tensor(getattr(norm, name)))

    def normalisation(self) -> ft.FeatureNorm:
        return ft.FeatureNorm(*(getattr(self, n).double().cpu().numpy() for n in ("mean_a", "std_a", "mean_b", "std_b")))

    # Normalised-space building blocks (what the losses use); windows are (B, C, T).
    def static_a(self, sa: torch.Tensor) -> torch.Tensor:
        """Human offsets (B, 22, 3) -> human-level static input (B, 23, 3)."""
        return torch.cat([sa, sa.new_zeros(sa.shape[0], 1, 3)], dim=1)

    def encode_a(self, xa: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        return self.enc_a(xa, self.static_a(sa))

    def encode_b(self, yb: torch.Tensor) -> torch.Tensor:
        return self.enc_b(yb, self._static_b(yb))

    def decode_a(self, z: torch.Tensor, sa: torch.Tensor, frames: int) -> torch.Tensor:
        return self.dec_a(z, self.static_a(sa), frames)

    def decode_b(self, z: torch.Tensor, frames: int) -> torch.Tensor:
        """Normalised robot features; the joint channels go through tanh so they stay inside the limits."""
        y = self.dec_b(z, self._static_b(z), frames)
        return torch.cat([torch.tanh(y[:, ft.R_DOF]), y[:, ft.NUM_DOF:]], dim=1)

    def _static_b(self, like: torch.Tensor) -> torch.Tensor:
        return self.static_b.to(like.dtype).expand(like.shape[0], -1, -1)

    def norm_a(self, xa: torch.Tensor) -> torch.Tensor:
        """Raw human features (B, T, Ca) -> normalised (B, Ca, T)."""
        return ((xa - self.mean_a.to(xa.dtype)) / self.std_a.to(xa.dtype)).transpose(1, 2)

    def norm_b(self, yb: torch.Tensor) -> torch.Tensor:
        return ((yb - self.mean_b.to(yb.dtype)) / self.std_b.to(yb.dtype)).transpose(1, 2)

    def denorm_b(self, yn: torch.Tensor) -> torch.Tensor:
        """Normalised (B, Cb, T) -> raw robot features (B, T, Cb)."""
        return yn.transpose(1, 2) * self.std_b.to(yn.dtype) + self.mean_b.to(yn.dtype)

    def transfer(self, xa: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        """Raw human features (B, T, Ca) and offsets (B, 22, 3) -> raw robot features (B, T, Cb); on a
        CPU in passes of ``CPU_CHUNK`` windows (every window is independent, the result is the same)."""
        if xa.device.type == "cpu" and xa.shape[0] > CPU_CHUNK:
            parts = zip(xa.split(CPU_CHUNK), sa.split(CPU_CHUNK), strict=True)
            return torch.cat([self._transfer(a, s) for a, s in parts])
        return self._transfer(xa, sa)

    def _transfer(self, xa: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        z = self.encode_a(self.norm_a(xa), sa.to(xa.dtype))
        return self.denorm_b(self.decode_b(z, xa.shape[1]))

    def latent_a(self, xa: torch.Tensor, sa: torch.Tensor) -> torch.Tensor:
        """Raw human features -> latent (B, P * latent_width, T / 4)."""
        return self.encode_a(self.norm_a(xa), sa.to(xa.dtype))

    def latent_b(self, yb: torch.Tensor) -> torch.Tensor:
        return self.encode_b(self.norm_b(yb))
