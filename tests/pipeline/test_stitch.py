"""Stitching: constant and linear signals come back exactly, seams are cross-faded."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.pipeline.stitch import stitch, window_weights
from ikmr_cli.pipeline.windows import WindowSpec, cut_windows


@pytest.mark.parametrize("n", [1, 10, 64, 65, 200, 1001])
@pytest.mark.parametrize("blend", [True, False])
def test_linear_and_constant_signals_are_exact(n: int, blend: bool) -> None:
    spec = WindowSpec(64, 16)
    t = np.arange(n, dtype=np.float64)
    x = np.stack([np.full(n, 3.5), 0.25 * t - 2.0, -t], axis=1)
    y = stitch(cut_windows(x, spec), n, spec, blend=blend)
    np.testing.assert_allclose(y, x, rtol=0, atol=1e-12)


def test_weights_sum_to_one_and_cross_fade() -> None:
    spec = WindowSpec(8, 4)
    w = window_weights(3, spec)
    np.testing.assert_allclose(w[0, 4:] + w[1, :4], 1.0)
    assert np.all(np.diff(w[1, :4]) > 0) and np.all(np.diff(w[0, 4:]) < 0)
    hard = window_weights(3, spec, blend=False)
    np.testing.assert_array_equal(hard[1, :4], [0, 0, 1, 1])


def test_disagreeing_windows_fade_instead_of_jumping() -> None:
    spec = WindowSpec(16, 8)
    n = 24
    wins = np.stack([np.zeros((16, 1)), np.ones((16, 1))])  # window 0 says 0, window 1 says 1
    blended = stitch(wins, n, spec)[:, 0]
    hard = stitch(wins, n, spec, blend=False)[:, 0]
    assert np.max(np.abs(np.diff(blended))) <= 1 / 9 + 1e-12  # eight even steps over the overlap
    assert np.max(np.abs(np.diff(hard))) == 1.0


def test_wrong_window_count_is_refused() -> None:
    spec = WindowSpec(8, 2)
    with pytest.raises(ValueError, match="windows"):
        stitch(np.zeros((1, 8, 1)), 20, spec)
