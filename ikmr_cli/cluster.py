"""Where a dataset command runs (``--engine local|ray``): the Ray connection, and ``map_clips`` on Ray.

Below every subpackage, like ``parallel``, so that the teacher, physics and the pipeline share one
connection and one clip map. Ray is an optional extra (``pip install "ikmr[ray]"``), imported only
when ``--engine ray`` is asked for; its absence and an address that cannot be reached are each one
line (``UsageError``, exit 2) before any work starts. See docs/cluster.md.
"""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from ikmr_cli.errors import IkmrError, UsageError
from ikmr_cli.files import first_line
from ikmr_cli.parallel import ClipFailure, call_clip, map_clips

T = TypeVar("T")
R = TypeVar("R")

ENGINES = ("local", "ray")
INSTALL = 'pip install "ikmr[ray]"'
PROBE_TIMEOUT_S = 5.0  # Ray itself retries an unreachable address for minutes
IN_FLIGHT_PER_CPU = 2  # tasks submitted ahead per CPU of the cluster: none idles between two tasks


@dataclass(frozen=True)
class Engine:
    """``local``: this machine's processes; ``ray``: Ray tasks on the cluster at ``address`` (None: a
    local Ray started for the run, with ``--workers`` CPUs)."""

    kind: str = "local"
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in ENGINES:
            raise UsageError(f"unknown engine {self.kind!r} (choose from {', '.join(ENGINES)})")
        if self.address is not None and self.kind != "ray":
            raise UsageError("--ray-address needs --engine ray")

    @property
    def ray(self) -> bool:
        return self.kind == "ray"


def import_ray() -> Any:
    """The ``ray`` module, or one line saying what to install."""
    try:
        import ray
    except ImportError:
        raise UsageError(f"--engine ray needs Ray, which is not installed here: {INSTALL}") from None
    return ray


def _probe(address: str) -> None:
    """Fail at once (one line) when nothing listens at a ``host:port`` address."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return  # "auto" and other forms are Ray's to resolve
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S).close()
    except OSError as exc:
        raise UsageError(f"cannot reach the Ray cluster at {address} ({exc.strerror or first_line(exc)})") from None


@contextmanager
def session(engine: Engine, num_cpus: int) -> Iterator[Any]:
    """Ray connected for the block: to ``engine.address``, or a local Ray of ``num_cpus`` CPUs started
    for it and shut down after it. A Ray this process has already connected (a script, a test) is used
    as it is and left running."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    if engine.address is not None:
        _probe(engine.address)
    kwargs = {"address": engine.address} if engine.address is not None else {"address": "local", "num_cpus": num_cpus}
    try:
        # The workers' own output stays in Ray's session logs: what a command reports comes back as results.
        ray.init(**kwargs, include_dashboard=False, logging_level="warning", log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
        where = engine.address or "a local Ray"
        raise UsageError(f"cannot start or join the Ray cluster at {where} ({first_line(exc)})") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_cpus(ray: Any) -> int:
    """CPUs of the connected cluster (at least one)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def get(ray: Any, ref: Any) -> Any:
    """``ray.get``, raising a task's own ``IkmrError`` (an ``OutputError`` with its ``finished``) as it was."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        if isinstance(exc.cause, IkmrError):
            raise exc.cause from None
        raise


def map_clips_on(engine: Engine, fn: Callable[[T], R], items: Iterable[T], workers: int = 1, desc: str = "clips",
                 progress: bool = True) -> Iterator[tuple[T, R | ClipFailure]]:
    """``parallel.map_clips`` on ``engine``: with Ray, one task per item, ``2`` per cluster CPU in flight,
    in the order they finish. The contract is the same: a failure per item, a task whose worker died
    fails its item ("worker process died"), an ``OutputError`` cancels the rest and is raised."""
    if not engine.ray:
        yield from map_clips(fn, items, workers, desc, progress)
        return
    from tqdm import tqdm

    items = list(items)
    with session(engine, workers) as ray, tqdm(total=len(items), desc=desc, unit="clip", dynamic_ncols=True,
                                                disable=not progress) as bar:
        task = ray.remote(call_clip)
        todo, running = iter(items), {}
        limit = IN_FLIGHT_PER_CPU * cluster_cpus(ray)
        try:
            while True:
                for item in todo:
                    running[task.remote(fn, item)] = item
                    if len(running) >= limit:
                        break
                if not running:
                    return
                [ref], _ = ray.wait(list(running), num_returns=1)
                item = running.pop(ref)
                try:
                    result = get(ray, ref)
                except IkmrError:
                    raise
                except Exception as exc:  # noqa: BLE001 - a lost worker or node fails its item only
                    result = ClipFailure(f"worker process died: {ClipFailure.from_exception(exc).message}")
                yield item, result
                bar.update()
        finally:
            for ref in running:
                ray.cancel(ref)
