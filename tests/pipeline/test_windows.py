"""Windows: counts, padding, and packing across clips into full batches."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.pipeline.windows import WindowPacker, WindowSpec, cut_windows, num_windows, window_starts


@pytest.mark.parametrize(("n", "expected"), [(1, 1), (63, 1), (64, 1), (65, 2), (112, 2), (113, 3), (1000, 21)])
def test_num_windows_covers_every_frame(n: int, expected: int) -> None:
    spec = WindowSpec(64, 16)
    assert num_windows(n, spec) == expected
    starts = window_starts(n, spec)
    assert starts[-1] + spec.length >= n > (starts[-2] + spec.length if len(starts) > 1 else 0)


def test_cut_windows_pads_with_last_frame() -> None:
    spec = WindowSpec(8, 2)
    x = np.arange(11, dtype=float)[:, None]
    w = cut_windows(x, spec)
    assert w.shape == (2, 8, 1)
    np.testing.assert_array_equal(w[0, :, 0], np.arange(8))
    np.testing.assert_array_equal(w[1, :, 0], [6, 7, 8, 9, 10, 10, 10, 10])


def test_short_clip_is_one_padded_window() -> None:
    w = cut_windows(np.ones((3, 5)), WindowSpec(64, 16))
    assert w.shape == (1, 64, 5)


def test_bad_spec_is_refused() -> None:
    with pytest.raises(ValueError, match="overlap"):
        WindowSpec(16, 16)


def test_packer_makes_full_batches_across_clips() -> None:
    spec = WindowSpec(8, 2)
    packer = WindowPacker(batch=4, spec=spec)
    lengths = {"a": 20, "b": 3, "c": 33}
    got: list = []
    for key, n in lengths.items():
        x = np.full((n, 2), ord(key), dtype=np.float32)
        packer.add(key, x, np.zeros((22, 3)))
        got.extend(packer.batches())
    got.extend(packer.flush())
    sizes = [len(b.keys) for b in got]
    assert all(s == 4 for s in sizes[:-1]) and sum(sizes) == sum(num_windows(n, spec) for n in lengths.values())
    keys = [k for b in got for k in b.keys]
    index = np.concatenate([b.index for b in got])
    for key, n in lengths.items():
        np.testing.assert_array_equal(index[[k == key for k in keys]], np.arange(num_windows(n, spec)))
    for b in got:  # every window carries its own clip's data
        assert np.all(b.xa[:, :, 0] == np.array([ord(k) for k in b.keys])[:, None])


def test_take_hands_out_what_is_queued_up_to_one_batch() -> None:
    spec = WindowSpec(8, 2)
    packer = WindowPacker(batch=4, spec=spec)
    packer.add("a", np.zeros((20, 2), np.float32), np.zeros((22, 3)))  # 3 windows
    assert packer.pending == 3
    first = packer.take()
    assert first.keys == ["a"] * 3 and packer.pending == 0
    np.testing.assert_array_equal(first.index, np.arange(3))
    packer.add("b", np.ones((32, 2), np.float32), np.zeros((22, 3)))  # 5 windows
    assert len(packer.take().keys) == 4 and packer.pending == 1
    assert [len(b.keys) for b in packer.flush()] == [1]
    with pytest.raises(ValueError, match="no windows"):
        packer.take()


def test_a_window_comes_out_the_same_whatever_its_batch_mates() -> None:
    """The shipped model on one window alone, among a few and in a full pass (at any place in it): the same
    bits (``infer.transfer_batch`` pads every call to one size)."""
    import torch

    from ikmr_cli import paths
    from ikmr_cli.model import features as ft
    from ikmr_cli.model.checkpoint import load_checkpoint
    from ikmr_cli.pipeline.infer import TRANSFER_CHUNK, transfer_batch

    model, _ = load_checkpoint(paths.DEFAULT_CHECKPOINT)
    rng, n = np.random.default_rng(0), TRANSFER_CHUNK["cpu"] + 37
    xa = (rng.standard_normal((n, 64, ft.HUMAN_DIM)) * model.std_a.numpy() + model.mean_a.numpy()).astype(np.float32)
    sa = rng.uniform(-0.3, 0.3, (22, 3)).astype(np.float32)
    packer = WindowPacker(batch=n, spec=WindowSpec(64, 16))
    packer.add_windows("all", xa, sa)
    whole = transfer_batch(model, packer.take())
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        for rows in (slice(0, 1), slice(5, 10), slice(n - 40, n)):
            packer.add_windows("part", xa[rows], sa)
            np.testing.assert_array_equal(transfer_batch(model, packer.take()), whole[rows])
    finally:
        torch.set_num_threads(threads)
