"""How the converter groups files for its workers (``engine.file_groups``)."""

from __future__ import annotations

from ikmr_cli.pipeline.engine import GROUP_SHARE, MAX_GROUP_BYTES, MIN_GROUP_BYTES, file_groups

MB = 1 << 20


def test_groups_keep_every_file_once_in_order_and_shrink_towards_the_end() -> None:
    sizes = [3 * MB + 7919 * i for i in range(400)]  # ~1.2 GB: the first groups reach the cap
    groups = list(file_groups(list(range(len(sizes))), sizes, workers=2))
    assert [i for g in groups for i in g] == list(range(len(sizes)))
    got = [sum(sizes[i] for i in g) for g in groups]
    assert max(got) <= MAX_GROUP_BYTES + max(sizes) and got[0] > MAX_GROUP_BYTES - max(sizes)
    assert all(size >= MIN_GROUP_BYTES for size in got[:-1])
    assert got[-3] < got[0] / 4  # the last ones are small: no worker waits long on another at the end


def test_a_small_dataset_is_still_spread_over_the_workers() -> None:
    sizes = [MB] * 6  # less than one least group
    groups = list(file_groups(list("abcdef"), sizes, workers=2))
    assert len(groups) >= 2 * GROUP_SHARE - 1 and "".join(c for g in groups for c in g) == "abcdef"
    assert list(file_groups(["one"], [0], workers=3)) == [["one"]]
    assert list(file_groups([], [], workers=2)) == []
