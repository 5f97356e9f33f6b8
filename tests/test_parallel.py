"""The clip pool: every item answered, a failing item reported with its reason, the rest unharmed."""

from __future__ import annotations

import math

from ikmr_cli.parallel import ClipFailure, map_clips


def test_in_process_keeps_order_and_reports_errors():
    out = list(map_clips(math.sqrt, [4.0, -1.0, 9.0], workers=1))
    assert [item for item, _ in out] == [4.0, -1.0, 9.0]
    assert out[0][1] == 2.0 and out[2][1] == 3.0
    assert isinstance(out[1][1], ClipFailure) and out[1][1].message == "ValueError: math domain error"


def test_two_workers_answer_every_item():
    out = dict(map_clips(math.sqrt, [4.0, -1.0, 9.0, 16.0], workers=2))
    assert out[4.0] == 2.0 and out[9.0] == 3.0 and out[16.0] == 4.0
    assert isinstance(out[-1.0], ClipFailure)
