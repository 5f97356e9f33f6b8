"""The manifest: records survive a torn last line, is_done needs the same hashes and the outputs."""

from __future__ import annotations

import errno
import io
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from ikmr_cli import files
from ikmr_cli.errors import OutputError
from ikmr_cli.pipeline.manifest import MANIFEST_NAME, Manifest, Record, options_hash


def test_torn_line_is_dropped_and_records_round_trip(tmp_path: Path) -> None:
    (tmp_path / "a.npz").write_bytes(b"x")
    m = Manifest(tmp_path)
    m.append(Record("a.npz", "ok", frames=10, seconds=1 / 3, outputs=["a.npz"], checkpoint="c1", options="o1"))
    m.append(Record("b.npz", "failed", checkpoint="c1", options="o1", error="b.npz: broken"))
    with open(tmp_path / MANIFEST_NAME, "a") as fh:
        fh.write('{"source": "c.npz", "sta')  # a kill in the middle of a line
    again = Manifest(tmp_path)
    assert sorted(again.records) == ["a.npz", "b.npz"]
    assert again.is_done("a.npz", "c1", "o1", tmp_path)
    assert not again.is_done("a.npz", "c2", "o1", tmp_path) and not again.is_done("a.npz", "c1", "o2", tmp_path)
    assert not again.is_done("b.npz", "c1", "o1", tmp_path)
    again.append(Record("a.npz", "ok", frames=11, outputs=["a.npz"], checkpoint="c1", options="o1"))
    lines = (tmp_path / MANIFEST_NAME).read_text().splitlines()
    assert all(json.loads(line) for line in lines) and len(lines) == 3
    again.compact()
    lines = (tmp_path / MANIFEST_NAME).read_text().splitlines()
    assert [json.loads(line)["frames"] for line in lines] == [11, 0]
    (tmp_path / "a.npz").unlink()
    assert not Manifest(tmp_path).is_done("a.npz", "c1", "o1", tmp_path)  # output gone: redo


def test_options_hash_is_stable_and_sensitive() -> None:
    assert options_hash({"a": 1, "b": ["x"]}) == options_hash({"b": ["x"], "a": 1})
    assert options_hash({"a": 1}) != options_hash({"a": 2})


def test_appends_from_many_threads_keep_every_line_whole(tmp_path: Path) -> None:
    manifest = Manifest(tmp_path)
    records = [Record(source=f"s/{i}.npz", status="ok", frames=i, error="x" * 2000) for i in range(64)]
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(manifest.append, records))
    again = Manifest(tmp_path)
    assert sorted(again.records) == sorted(r.source for r in records)
    assert all(again.records[r.source] == r for r in records)


def test_a_record_the_disk_cannot_take_leaves_no_torn_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """ENOSPC in the middle of a line (the first half written): the line is cut off again, the error is
    an OutputError naming the manifest, and the records are as before."""
    m = Manifest(tmp_path)
    m.append(Record("a.npz", "ok", frames=1, checkpoint="c", options="o"))
    before = (tmp_path / MANIFEST_NAME).read_bytes()

    class HalfFull(io.FileIO):
        def write(self, data) -> int:
            if getattr(self, "wrote", False):
                raise OSError(errno.ENOSPC, "No space left on device")
            self.wrote = True
            return super().write(bytes(data)[: len(data) // 2])

    monkeypatch.setattr(files, "open", lambda path, mode, buffering: HalfFull(path, "a"), raising=False)
    with pytest.raises(OutputError, match=f"{MANIFEST_NAME}: cannot append a record"):
        m.append(Record("b.npz", "ok", frames=2, checkpoint="c", options="o"))
    assert (tmp_path / MANIFEST_NAME).read_bytes() == before and sorted(m.records) == ["a.npz"]
