"""What one ``ikmr convert`` run keeps while it goes: the counts, the records, the progress bar and the
first output-side failure (after which no new clip starts). Shared by the converter's threads and the
done-callbacks of its worker processes' results (or, with ``--engine ray``, the driver's loop), under one
lock."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from concurrent.futures import Future
from dataclasses import dataclass, field

from tqdm import tqdm

from ikmr_cli.errors import OutputError
from ikmr_cli.parallel import ClipFailure
from ikmr_cli.pipeline.manifest import Manifest, Record
from ikmr_cli.pipeline.work import ClipSettings, Job
from ikmr_cli.robot.fk import G1Kinematics


@dataclass
class ConvertSummary:
    """Counts of a run and its records (failed and skipped ones carry the reason); ``skipped`` counts
    the files already done, the files that hold no motion and the links that lead nowhere."""

    ok: int = 0
    failed: int = 0
    skipped: int = 0
    frames: int = 0
    seconds: float = 0.0
    records: list[Record] = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def table(self) -> str:
        rows = [("files ok", f"{self.ok}"), ("files failed", f"{self.failed}"), ("files skipped", f"{self.skipped}"),
                ("frames", f"{self.frames}"), ("wall time", f"{self.seconds:.2f} s"),
                ("frames/s", f"{self.frames_per_s:,.0f}")]
        return "\n".join(f"{k:<14}{v:>14}" for k, v in rows)


@dataclass
class RunState:
    """State shared by the threads of one run: manifest, summary, progress bar (under one lock), and the
    first output failure, after which no new clip starts."""

    settings: ClipSettings
    kin: G1Kinematics
    manifest: Manifest
    summary: ConvertSummary
    bar: tqdm
    lock: threading.Lock = field(default_factory=threading.Lock)
    stopped: OutputError | None = None  # the output side failed (a full disk): no new clip starts

    def record(self, rec: Record) -> None:
        try:
            self.manifest.append(rec)
        except OutputError as exc:
            self.stop(exc)
            return
        with self.lock:
            self.summary.records.append(rec)
            if rec.status == "ok":
                self.summary.ok += 1
                self.summary.frames += rec.frames
                self.bar.update(rec.frames)
            elif rec.status == "skipped":
                self.summary.skipped += 1
            else:
                self.summary.failed += 1

    def stop(self, exc: OutputError) -> None:
        """Stop scheduling clips: the first output failure is the one reported."""
        with self.lock:
            self.stopped = self.stopped or exc

    def fail(self, job: Job, error: str) -> None:
        self.record(self.settings.failed(job, error))

    def unprepared(self, job: Job, failure: ClipFailure) -> None:
        """A file ``prepare`` could not use: counted as skipped when it holds no motion, else failed."""
        if failure.skipped:
            self._take([failure])
        else:
            self.fail(job, failure.message)

    def recorder(self, jobs: list[Job]) -> Callable[[Future], None]:
        """A done-callback that records a worker's Records (or the reason its worker died)."""
        def done(fut: Future) -> None:
            if not fut.cancelled():  # stopped before it began (Ctrl-C): no record, a rerun converts it
                self.collect(jobs, fut.result)
        return done

    def collect(self, jobs: list[Job], result: Callable[[], list[Record | ClipFailure]]) -> None:
        """Record what a worker's call over ``jobs`` returned (``result()``: its Records, and a
        ``ClipFailure`` for each file that holds no motion), or what it raised: an ``OutputError`` keeps
        the records of the clips written before it and stops the run; anything else means the worker
        died, which fails its clips only."""
        try:
            records = result()
        except OutputError as exc:  # the clips written before it keep their records; a rerun does the rest
            self._take(exc.finished)
            self.stop(exc)
            return
        except BaseException as exc:  # noqa: BLE001 - a dead worker fails its clips only
            for job in jobs:
                self.fail(job, f"worker process died: {ClipFailure.from_exception(exc).message}")
            return
        self._take(records)

    def _take(self, records: Iterable[Record | ClipFailure]) -> None:
        for rec in records:
            if isinstance(rec, ClipFailure):  # no motion in the file: counted, no record
                with self.lock:
                    self.summary.skipped += 1
            else:
                self.record(rec)
