"""Skeleton graphs and the layers that work on them: graph convolution (paper eq. 3) and pooling (eq. 4).

A skeleton level is a tree of nodes; the feature channels of a window are assigned to nodes (a node may
own any number of channels, so the network's first and last layers read and write the feature arrays
of ``features.py`` directly). The graph convolution is one masked ``conv1d`` over all channels: output
channels of node i only see input channels of nodes within topological distance ``reach`` of i, with a
temporal kernel. That is eq. 3 (a per-neighbour kernel summed over the neighbourhood; the 1/|N_i| is
absorbed into the weights) computed as a single dense, vectorised convolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class Skeleton:
    """A tree of named nodes (``parents[i] < 0`` for the root)."""

    names: tuple[str, ...]
    parents: tuple[int, ...]

    @property
    def size(self) -> int:
        return len(self.names)

    def distances(self) -> np.ndarray:
        """(N, N) topological distance (number of edges) between every pair of nodes."""
        n = self.size
        adj = np.zeros((n, n), dtype=bool)
        for i, p in enumerate(self.parents):
            if p >= 0:
                adj[i, p] = adj[p, i] = True
        dist = np.full((n, n), n + 1, dtype=np.int64)
        np.fill_diagonal(dist, 0)
        frontier = np.eye(n, dtype=bool)
        for d in range(1, n):
            frontier = (frontier.astype(np.int64) @ adj.astype(np.int64)) > 0
            newly = frontier & (dist > d)
            if not newly.any():
                break
            dist[newly] = d
        return dist

    def neighbourhood(self, reach: int) -> np.ndarray:
        """(N, N) bool: node j is in node i's neighbourhood (distance <= reach, self included)."""
        return self.distances() <= reach


def pooling_matrix(groups: list[int], n_coarse: int) -> np.ndarray:
    """(n_coarse, n_fine) averaging matrix of eq. 4: coarse node k is the mean of its fine nodes."""
    fine = len(groups)
    mat = np.zeros((n_coarse, fine))
    mat[groups, np.arange(fine)] = 1.0
    counts = mat.sum(axis=1, keepdims=True)
    if (counts == 0).any():
        raise ValueError("pooling leaves a coarse node without fine nodes")
    return mat / counts


class SkeletonConv(nn.Module):
    """Graph convolution over a skeleton with a temporal kernel, plus the static (offset) branch.

    ``in_nodes``/``out_nodes`` give the node of every input/output channel. The static skeleton
    offsets (B, N, 3) enter as extra input channels that are constant over time; their contribution
    is computed in closed form (the kernel summed over its taps), which is exactly the concatenation
    of eq. 3 without convolving constant channels frame by frame. ``stride`` 2 halves the frame
    count; ``upsample`` doubles it with a transposed convolution (kernel 4), the decoder's way up.
    """

    def __init__(self, skeleton: Skeleton, in_nodes: np.ndarray, out_nodes: np.ndarray, *, kernel: int,
                 stride: int = 1, reach: int = 1, upsample: bool = False, static_dim: int = 3):
        super().__init__()
        if upsample and (kernel != 4 or stride != 1):
            raise ValueError("an upsampling graph conv has kernel 4 and no stride")
        self.upsample = upsample
        # Masks and the initial weights are built in numpy: the tensors are small, and torch's
        # multi-threaded kernels on them cost more than the work when the cores are busy.
        near = skeleton.neighbourhood(reach)
        static_nodes = np.repeat(np.arange(skeleton.size), static_dim)
        mask = near[np.ix_(out_nodes, in_nodes)].astype(np.float32)
        self.stride, self.padding = stride, (1 if upsample else kernel // 2)
        self.register_buffer("mask", torch.from_numpy(mask[..., None]), persistent=False)
        self.register_buffer("static_mask", torch.from_numpy(near[np.ix_(out_nodes, static_nodes)].astype(np.float32)),
                             persistent=False)
        bound = np.sqrt(1.0 / (np.maximum(mask.sum(1), 1) * kernel)).astype(np.float32)[:, None, None]
        uniform = torch.rand(len(out_nodes), len(in_nodes), kernel).numpy()
        self.weight = nn.Parameter(torch.from_numpy((uniform * 2 - 1) * bound))
        self.static_weight = nn.Parameter(torch.zeros(len(out_nodes), len(static_nodes)))
        self.bias = nn.Parameter(torch.zeros(len(out_nodes)))

    def forward(self, x: torch.Tensor, static: torch.Tensor) -> torch.Tensor:
        """x (B, C_in, T), static (B, N, 3) -> (B, C_out, T') with T' = ceil(T / stride) or 2 T."""
        weight = (self.weight * self.mask).to(x.dtype)
        if self.upsample:
            y = F.conv_transpose1d(x.contiguous(), weight.transpose(0, 1), stride=2, padding=1)
        else:
            y = F.conv1d(x.contiguous(), weight, stride=self.stride, padding=self.padding)
        bias = static.flatten(1).to(x.dtype) @ (self.static_weight * self.static_mask).T.to(x.dtype)
        return y.add_((bias + self.bias.to(x.dtype))[..., None])


class SkeletonPool(nn.Module):
    """Average the uniform-width node features of a fine skeleton onto a coarse one (eq. 4)."""

    def __init__(self, groups: list[int], n_coarse: int):
        super().__init__()
        self.register_buffer("mat", torch.as_tensor(pooling_matrix(groups, n_coarse)).float(), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, N_fine * C, T) -> (B, N_coarse * C, T)."""
        b, _, t = x.shape
        nodes = x.reshape(b, self.mat.shape[1], -1, t)
        return torch.einsum("kn,bnct->bkct", self.mat.to(x.dtype), nodes).reshape(b, -1, t)

    def pool_static(self, s: torch.Tensor) -> torch.Tensor:
        """Skeleton offsets (B, N_fine, 3) -> (B, N_coarse, 3), the static branch of the coarse level."""
        return torch.einsum("kn,bnc->bkc", self.mat.to(s.dtype), s)


class SkeletonUnpool(nn.Module):
    """Copy every coarse node's features to each of its fine nodes (the decoder's inverse of pooling)."""

    def __init__(self, groups: list[int]):
        super().__init__()
        self.register_buffer("groups", torch.as_tensor(groups), persistent=False)

    def forward(self, x: torch.Tensor, n_coarse: int) -> torch.Tensor:
        """x (B, N_coarse * C, T) -> (B, N_fine * C, T)."""
        b, _, t = x.shape
        return x.reshape(b, n_coarse, -1, t)[:, self.groups].reshape(b, -1, t)


def uniform_nodes(n_nodes: int, width: int) -> np.ndarray:
    """Channel-to-node map of a hidden layer with ``width`` channels per node."""
    return np.repeat(np.arange(n_nodes), width)
