from __future__ import annotations

import numpy as np
import torch

from ikmr_cli.model.graph import Skeleton, SkeletonConv, SkeletonPool, SkeletonUnpool, uniform_nodes

CHAIN = Skeleton(names=("a", "b", "c", "d"), parents=(-1, 0, 1, 2))


def test_distances_and_neighbourhood():
    d = CHAIN.distances()
    assert d[0, 3] == 3 and d[1, 2] == 1 and np.all(np.diag(d) == 0)
    assert CHAIN.neighbourhood(1).sum(1).tolist() == [2, 3, 3, 2]


def test_conv_only_sees_the_neighbourhood():
    """Perturbing node d's input changes node a's output only when d is within reach."""
    torch.manual_seed(0)
    conv = SkeletonConv(CHAIN, uniform_nodes(4, 2), uniform_nodes(4, 3), kernel=3, reach=2)
    x, s = torch.randn(1, 8, 10), torch.zeros(1, 4, 3)
    x2 = x.clone()
    x2[:, 6:8] += 1.0  # node d
    dy = (conv(x2, s) - conv(x, s)).abs().reshape(4, 3, 10).sum((1, 2))
    assert dy[0] == 0 and dy[1] > 0 and dy[2] > 0 and dy[3] > 0


def test_strided_and_upsampling_lengths():
    down = SkeletonConv(CHAIN, uniform_nodes(4, 2), uniform_nodes(4, 2), kernel=5, stride=2)
    up = SkeletonConv(CHAIN, uniform_nodes(4, 2), uniform_nodes(4, 2), kernel=4, upsample=True)
    s = torch.zeros(2, 4, 3)
    assert down(torch.randn(2, 8, 64), s).shape == (2, 8, 32)
    assert up(torch.randn(2, 8, 16), s).shape == (2, 8, 32)


def test_pool_and_unpool():
    pool, unpool = SkeletonPool([0, 0, 1, 1], 2), SkeletonUnpool([0, 0, 1, 1])
    x = torch.arange(8.0).reshape(1, 4, 2, 1).expand(1, 4, 2, 3).reshape(1, 8, 3)
    p = pool(x).reshape(1, 2, 2, 3)
    assert torch.allclose(p[0, 0, :, 0], torch.tensor([1.0, 2.0]))  # mean of nodes a, b
    assert unpool(pool(x), 2).shape == x.shape
