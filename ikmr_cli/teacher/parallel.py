"""A process pool over clips: one result or one error per item, a progress bar, nothing stops the rest."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class ClipError:
    """Why one item failed: a one-line message (the exception's, naming the file where it does)."""

    message: str

    @classmethod
    def from_exception(cls, exc: BaseException) -> ClipError:
        text = str(exc).strip().splitlines()
        return cls(f"{type(exc).__name__}: {text[0] if text else 'no message'}")


def _init_worker() -> None:
    """One core per worker (the pool is the parallelism), without importing torch just for that."""
    os.environ["OMP_NUM_THREADS"] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _call(fn: Callable[[T], R], item: T) -> R | ClipError:
    try:
        return fn(item)
    except Exception as exc:  # noqa: BLE001 - one bad clip is reported, never fatal
        return ClipError.from_exception(exc)


def map_clips(
    fn: Callable[[T], R], items: Iterable[T], workers: int = 1, desc: str = "clips"
) -> Iterator[tuple[T, R | ClipError]]:
    """Yield ``(item, fn(item))`` or ``(item, ClipError)`` as each item finishes (any order when
    ``workers > 1``). ``fn`` must be a module-level function (it is sent to spawned processes);
    ``workers <= 1`` runs in this process, in order."""
    items = list(items)
    with tqdm(total=len(items), desc=desc, unit="clip", dynamic_ncols=True) as bar:
        if workers <= 1 or len(items) <= 1:
            for item in items:
                yield item, _call(fn, item)
                bar.update()
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(_call, fn, item): item for item in items}
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - a crashed worker fails its item only
                    result = ClipError.from_exception(exc)
                yield futures[fut], result
                bar.update()
