"""Curation: keep the clips the robot can do with little help, drop the rest with reasons.

Reads the per-clip stats that ``track_dataset`` appends to ``OUT_DIR/index.jsonl`` and applies
``CurationThresholds`` (defaults and their reasoning in docs/tracker.md), or those that ``filter_paths``
appends to ``filter.jsonl`` and applies ``FilterCuration`` (what finetuning uses). The curated set is
``OUT_DIR/curated.jsonl``: one index record per kept clip, what finetuning reads.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field, fields
from pathlib import Path

from ikmr_cli.errors import InputError, InputNotFound
from ikmr_cli.files import read_jsonl, write_text
from ikmr_cli.teacher.pairs import INDEX

CURATED = "curated.jsonl"


@dataclass(frozen=True)
class CurationThresholds:
    """A clip is dropped when any of its tracking stats (``TrackStats``) exceeds its threshold."""

    mean_force_bw: float = 0.25  # mean assist force, fraction of body weight
    peak_force_bw: float = 1.0  # largest per-frame assist force: the robot never hangs on it entirely
    mean_torque: float = 30.0  # N m, mean assist torque
    mean_joint_err: float = 0.1  # rad, mean |q_sim - q_ref|
    mean_body_err: float = 0.08  # m, mean key-body position error


@dataclass(frozen=True)
class FilterCuration:
    """A dynamics-filtered clip (``physics.filter_dataset`` record) is dropped when the floor still could not
    supply much of what it needs, or when the filter had to move it far from the network's output."""

    residual_bw_mean: float = 0.02  # body weights of base wrench left unsupplied, mean over frames
    deviation_cm_mean: float = 8.0  # cm, mean key-body distance from the unfiltered trajectory


@dataclass
class Curation:
    """Kept index records, dropped ones with their reasons, and how often each reason occurred."""

    kept: list[dict] = field(default_factory=list)
    dropped: list[tuple[dict, list[str]]] = field(default_factory=list)

    def reason_counts(self) -> Counter:
        return Counter(name for _, reasons in self.dropped for name in (r.split(" ")[0] for r in reasons))

    def summary(self) -> str:
        """One line: kept/dropped counts and the reasons by frequency."""
        why = ", ".join(f"{name} {n}" for name, n in self.reason_counts().most_common())
        return f"curated: {len(self.kept)} kept, {len(self.dropped)} dropped" + (f" ({why})" if why else "")


def reasons(record: dict, thresholds: CurationThresholds | FilterCuration) -> list[str]:
    """Why a clip is dropped: one ``"<stat> <value> > <threshold>"`` per exceeded threshold."""
    out = []
    for f in fields(thresholds):
        if f.name not in record:
            raise InputError(f"index record {record.get('id', '?')!r} has no {f.name}")
        value, limit = float(record[f.name]), getattr(thresholds, f.name)
        if not value <= limit:  # NaN fails too
            out.append(f"{f.name} {value:.4g} > {limit:.4g}")
    return out


def curate(records: list[dict], thresholds: CurationThresholds | FilterCuration = CurationThresholds()) -> Curation:
    """Split index records into kept and dropped (with reasons)."""
    result = Curation()
    for record in records:
        why = reasons(record, thresholds)
        if why:
            result.dropped.append((record, why))
        else:
            result.kept.append(record)
    return result


def read_index(out_dir: str | Path, index: str = INDEX) -> list[dict]:
    """The index records of ``out_dir`` (``index``: the tracker's or the filter's) whose output file
    exists, the last one per clip id."""
    path = Path(out_dir) / index
    if not path.is_file():
        raise InputNotFound(f"{path}: no index of tracked or filtered clips")
    records: dict[str, dict] = {}
    for n, record in read_jsonl(path):
        if not isinstance(record, dict) or "id" not in record or "file" not in record:
            raise InputError(f"{path}:{n}: not a tracking or filter record")
        if (path.parent / record["file"]).is_file():
            records[record["id"]] = record
    return list(records.values())


def curate_dir(out_dir: str | Path, thresholds: CurationThresholds | FilterCuration = CurationThresholds(),
               index: str = INDEX) -> Curation:
    """Curate a ``track_dataset`` (or, with its ``index``, ``filter_paths``) output folder and write its
    ``curated.jsonl`` atomically."""
    out_dir = Path(out_dir)
    result = curate(read_index(out_dir, index), thresholds)
    write_text(out_dir / CURATED, "".join(json.dumps(r) + "\n" for r in result.kept))
    return result
