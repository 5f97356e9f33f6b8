from __future__ import annotations

import torch

from ikmr_cli.model import features as ft
from ikmr_cli.model import topology as topo
from ikmr_cli.model.ikmr import IKMR


def test_shapes():
    torch.manual_seed(0)
    model = IKMR().eval()
    xa, sa = torch.randn(3, 64, ft.HUMAN_DIM), torch.randn(3, 22, 3) * 0.1
    with torch.no_grad():
        yb = model.transfer(xa, sa)
        z = model.latent_a(xa, sa)
        assert yb.shape == (3, 64, ft.ROBOT_DIM)
        assert z.shape == (3, topo.PRIMAL.size * model.cfg.latent_width, 16)
        assert model.latent_b(yb).shape == z.shape
        assert model.decode_a(model.encode_a(model.norm_a(xa), sa), sa, 64).shape == (3, ft.HUMAN_DIM, 64)
        assert model.transfer(xa[:, :50], sa).shape == (3, 50, ft.ROBOT_DIM)  # any length


def test_decoded_joints_never_leave_the_limits():
    """Even absurd inputs and weights give joint channels inside [-1, 1] (the limits)."""
    torch.manual_seed(0)
    model = IKMR().eval()
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(50.0)
        yb = model.transfer(torch.randn(2, 64, ft.HUMAN_DIM) * 1e3, torch.randn(2, 22, 3))
    assert yb[..., ft.R_DOF].abs().max() <= 1.0
    assert torch.isfinite(yb).all()


def test_offsets_condition_the_transfer():
    """The static branch: different human skeletons change the output."""
    torch.manual_seed(0)
    model = IKMR().eval()
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.1)
    xa = torch.randn(1, 64, ft.HUMAN_DIM)
    with torch.no_grad():
        a = model.transfer(xa, torch.zeros(1, 22, 3))
        b = model.transfer(xa, torch.ones(1, 22, 3) * 0.2)
    assert (a - b).abs().max() > 1e-3


def test_cpu_passes_give_the_one_batch_result(monkeypatch):
    """``transfer`` splits a large CPU batch into passes; each window's output is unchanged."""
    from ikmr_cli.model import ikmr

    torch.manual_seed(0)
    model = IKMR().eval()
    xa, sa = torch.randn(11, 64, ft.HUMAN_DIM), torch.randn(11, 22, 3) * 0.1
    with torch.no_grad():
        whole = model.transfer(xa, sa)
        monkeypatch.setattr(ikmr, "CPU_CHUNK", 4)
        parts = model.transfer(xa, sa)
    assert parts.shape == whole.shape
    torch.testing.assert_close(parts, whole, atol=1e-5, rtol=1e-5)
