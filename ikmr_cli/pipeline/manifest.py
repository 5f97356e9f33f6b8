"""The conversion manifest: ``out_dir/manifest.jsonl``, one JSON record per source file.

A record is appended (and flushed to disk) only after every output of its file was renamed into place,
so a converter killed at any moment leaves either a finished file with its record or no record (the
file is then redone). A half-written last line, the trace of such a kill, is ignored on load. At the
end of a run the manifest is rewritten atomically with one record per source file, the latest.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ikmr_cli.files import append_jsonl, atomic, read_jsonl

MANIFEST_NAME = "manifest.jsonl"


@dataclass
class Record:
    """What happened to one source file (paths relative to the source root and out_dir)."""

    source: str
    status: str  # "ok" | "failed" | "skipped" (a source entry that is no file: ``error`` says why)
    frames: int = 0  # output frames at the model rate
    seconds: float = 0.0  # duration of the clip
    outputs: list[str] = field(default_factory=list)
    checkpoint: str = ""  # sha256 of the checkpoint (or the method name for ik/direct)
    options: str = ""  # options_hash of the run
    error: str | None = None
    checks: dict | None = None  # physics.checks report, with --check
    guard: dict | None = None  # ikmr: the guard's measures (pipeline.guard.GuardReport)
    fallback: str | None = None  # "ik" when the guard rejected the network's output and IK redid the clip
    filter: dict | None = None  # --filter: the dynamics filter's figures, or {"lost": why} (written unfiltered)


def options_hash(options: dict) -> str:
    """A short, stable hash of the options that change what is written."""
    blob = json.dumps(options, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


class Manifest:
    """Append-only JSONL log of records, keyed by source path (the last record of a source wins)."""

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / MANIFEST_NAME
        self.records: dict[str, Record] = {}
        self._lock = threading.Lock()
        if self.path.exists():
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):  # cut an interrupted last line before appending
                os.truncate(self.path, data.rfind(b"\n") + 1)
            for _, value in read_jsonl(self.path):
                try:
                    rec = Record(**value)
                except TypeError:
                    continue  # a line of another shape
                self.records[rec.source] = rec

    def is_done(self, source: str, checkpoint: str, options: str, out_dir: Path) -> bool:
        """True when ``source`` was converted with this checkpoint and options and its outputs exist."""
        rec = self.records.get(source)
        return (rec is not None and rec.status == "ok" and rec.checkpoint == checkpoint
                and rec.options == options and all((Path(out_dir) / o).is_file() for o in rec.outputs))

    def append(self, rec: Record) -> None:
        """Add a record: one line, written through to the OS at once, so a killed converter keeps every
        record it appended (a kill can at worst cut this one line). Not fsynced: the outputs it names
        are not either (a power cut can lose both, and the rerun then redoes the file). A line that
        cannot be written whole (a full disk) is cut off again and raised as ``OutputError``.
        Thread-safe."""
        with self._lock:
            append_jsonl(self.path, asdict(rec))
            self.records[rec.source] = rec

    def compact(self) -> None:
        """Rewrite the file atomically with one record per source file (``OutputError`` when it cannot
        be: the appended file stays as it was, as valid)."""
        with atomic(self.path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
            for source in sorted(self.records):
                fh.write(json.dumps(asdict(self.records[source])) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
