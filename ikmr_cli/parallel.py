"""A process pool over clips: one result or one failure per item, a progress bar, nothing stops the rest.

Below every subpackage (it knows no motion type), so that the teacher, physics and the pipeline all
share it. An output-side ``OSError`` (a full disk) is not one clip's failure: it stops the pool and
is raised, since every clip after it would fail alike.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from tqdm import tqdm

from ikmr_cli.errors import OutputError, Skipped

T = TypeVar("T")
R = TypeVar("R")


@dataclass
class IndexedRun:
    """What a run over clip files that indexes each clip did (``ikmr track``, ``ikmr filter``): the index
    record of each clip done (with its ``frames``), the clips skipped as already indexed, the ones that
    failed with why, and the wall time."""

    records: list[dict] = field(default_factory=list)
    skipped: int = 0
    failed: list[tuple[Path, str]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        return sum(r["frames"] for r in self.records)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass(frozen=True)
class ClipFailure:
    """Why one item failed: a one-line message (the exception's, naming the file where it does);
    ``skipped``: the item is no work item (a :class:`Skipped` error), not a failure."""

    message: str
    skipped: bool = False

    @classmethod
    def from_exception(cls, exc: BaseException) -> ClipFailure:
        text = str(exc).strip().splitlines()
        return cls(f"{type(exc).__name__}: {text[0] if text else 'no message'}", isinstance(exc, Skipped))


def _init_worker() -> None:
    """One core per worker (the pool is the parallelism), without importing torch just for that."""
    os.environ["OMP_NUM_THREADS"] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def call_clip(fn: Callable[[T], R], item: T) -> R | ClipFailure:
    """``fn(item)``, or why it failed (an ``OutputError`` is raised: it is no one clip's fault)."""
    try:
        return fn(item)
    except OutputError:
        raise
    except Exception as exc:  # noqa: BLE001 - one bad clip is reported, never fatal
        return ClipFailure.from_exception(exc)


def map_clips(
    fn: Callable[[T], R], items: Iterable[T], workers: int = 1, desc: str = "clips", progress: bool = True
) -> Iterator[tuple[T, R | ClipFailure]]:
    """Yield ``(item, fn(item))`` or ``(item, ClipFailure)`` as each item finishes (any order when
    ``workers > 1``). ``fn`` must be a module-level function (it is sent to spawned processes);
    ``workers <= 1`` runs in this process, in order. An :class:`OutputError` from ``fn`` cancels the
    items not yet started and is raised."""
    items = list(items)
    with tqdm(total=len(items), desc=desc, unit="clip", dynamic_ncols=True, disable=not progress) as bar:
        if workers <= 1 or len(items) <= 1:
            for item in items:
                yield item, call_clip(fn, item)
                bar.update()
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(call_clip, fn, item): item for item in items}
            try:
                for fut in as_completed(futures):
                    try:
                        result = fut.result()
                    except OutputError:
                        raise
                    except Exception as exc:  # noqa: BLE001 - a crashed worker fails its item only
                        result = ClipFailure.from_exception(exc)
                    yield futures[fut], result
                    bar.update()
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
