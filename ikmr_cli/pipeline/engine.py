"""What both converter engines share: the local processes (``pipeline.convert``) and Ray
(``pipeline.ray_engine``).

The options of ``ikmr convert``, the tuning constants of the streaming model path, how files are grouped
for the workers, and the teacher's per-file work for ``--method ik`` and
``--method direct``. Both engines import this module; neither imports the other at file level.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TypeVar

import torch

from ikmr_cli import paths
from ikmr_cli.cluster import Engine
from ikmr_cli.errors import UsageError
from ikmr_cli.io.exports import BEYONDMIMIC_FPS
from ikmr_cli.io.readers import ReadOptions
from ikmr_cli.model.checkpoint import check_device
from ikmr_cli.pipeline.work import FALLBACKS
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.teacher import retarget_direct, retarget_ik
from ikmr_cli.teacher.contact import motion_contacts

METHODS = ("ikmr", "ik", "direct")
# Queued windows worth a model call of their own while the next file is still being read (batches
# of this size already run near the model's per-window speed on a CPU).
EARLY_WINDOWS = 64
READ_AHEAD = 4  # files being read per worker process, ahead of the model
# Files per worker call with the network in the workers (CPU), by their size on disk: the remaining
# bytes over ``GROUP_SHARE`` calls per worker (big calls first, small ones at the end: no worker idles
# long at the end of a run), within these bounds (a group's windows fill the network's calls of
# ``infer.TRANSFER_CHUNK``; its clips are held in memory together). ~5 kB a frame at 30 fps in AMASS
# layout at 120 fps: 16 MB ~ 3k frames ~ 64 windows, 128 MB ~ 24k frames.
GROUP_SHARE = 3
MIN_GROUP_BYTES = 16 << 20
MAX_GROUP_BYTES = 128 << 20
DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}
T = TypeVar("T")


@dataclass(frozen=True)
class ConvertOptions:
    """What ``ikmr convert`` does; ``hashed`` are the options that change the outputs."""

    method: str = "ikmr"
    formats: tuple[str, ...] = ("npz",)
    checkpoint: Path = paths.DEFAULT_CHECKPOINT
    batch: int = 1024  # windows per model call
    device: str = "cpu"
    dtype: str = "float32"
    fps: float = BEYONDMIMIC_FPS  # rate of the BeyondMimic / holosoma exports
    window: int | None = None  # window length; default the checkpoint's
    check: bool = False
    overwrite: bool = False
    workers: int = 2  # worker processes (ikmr: read and write; ik, direct: the teacher)
    progress: bool = True
    read: ReadOptions = ReadOptions()  # --body-model, --joint-map, --asf
    fallback: str = "ik"  # ikmr: what a clip the guard rejects becomes (pipeline.guard)
    refine: bool = True  # ikmr: the batched refinement of the network's output (robot.refine)
    filter: bool = False  # every method: the dynamics filter on each clip before writing (physics.filter)
    engine: Engine = Engine()  # where it runs: these processes, or Ray tasks (pipeline.ray_engine)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise UsageError(f"unknown method {self.method!r} (choose from {', '.join(METHODS)})")
        if self.dtype not in DTYPES:
            raise UsageError(f"unknown dtype {self.dtype!r} (choose from {', '.join(DTYPES)})")
        if self.fallback not in FALLBACKS:
            raise UsageError(f"unknown fallback {self.fallback!r} (choose from {', '.join(FALLBACKS)})")
        if self.batch < 1 or self.workers < 1:
            raise UsageError("batch and workers must be at least 1")
        if self.method == "ikmr" and not self.engine.ray:  # on Ray: the cluster's GPUs (pipeline.ray_engine)
            check_device(self.device)

    @property
    def model_in_workers(self) -> bool:
        """ikmr on a CPU: each worker holds the network and converts whole files; a GPU's network stays
        in one process that serves the workers (CUDA does not survive a fork, and one GPU is not shared
        well between processes)."""
        return self.device == "cpu"

    def hashed(self) -> dict:
        keep = ("method", "formats", "dtype", "fps", "check", "window", "filter") + (
            ("fallback", "refine") if self.method == "ikmr" else ())
        return {k: v for k, v in asdict(self).items() if k in keep} | {"read": self.read.describe()}


def file_groups(items: Sequence[T], sizes: Sequence[int], workers: int) -> Iterator[list[T]]:
    """``items`` (files of ``sizes`` bytes) in order, in groups for ``workers``: each group is closed once
    it holds the remaining bytes' share (``GROUP_SHARE`` groups per worker), kept within
    ``MIN_GROUP_BYTES`` (or the first share, when that is less: a small dataset still spreads over the
    workers) and ``MAX_GROUP_BYTES``."""
    left = sum(sizes)
    least = min(MIN_GROUP_BYTES, left // (GROUP_SHARE * workers))
    group, n = [], 0
    for item, size in zip(items, sizes, strict=True):
        group.append(item)
        n += size
        if n >= min(MAX_GROUP_BYTES, max(least, left // (GROUP_SHARE * workers))):
            yield group
            left -= n
            group, n = [], 0
    if group:
        yield group


def file_size(path: Path) -> int:
    """A file's size in bytes for ``file_groups`` (0 if it cannot be read: its worker reports why)."""
    try:
        return path.stat().st_size
    except OSError:
        return 0


def teacher_clip(path: Path, method: str, fps: float, read: ReadOptions = ReadOptions()) -> RobotMotion:
    """Process-pool work for ik/direct: read, resample to the model rate, retarget; the source's foot
    contacts go with it."""
    motion = read.read(path, fps)
    robot = retarget_ik(motion) if method == "ik" else retarget_direct(motion)
    return replace(robot, contacts=motion_contacts(motion))
