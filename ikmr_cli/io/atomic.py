"""Atomic file writes: every output is written under a temporary name beside its target and renamed
into place when complete, so a reader (or a rerun after a crash) sees the old file, no file, or the
whole new one — never a partial file."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

TEMP_SUFFIX = ".tmp"  # temporary files are ``.<name>.<random>.tmp``: a rerun removes stale ones


@contextmanager
def atomic(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed onto ``path`` when the block succeeds and removed
    when it fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    with atomic(path) as tmp:
        tmp.write_text(text)


def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` (uncompressed) to ``path`` atomically."""
    with atomic(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def save_figure(path: str | Path, fig, dpi: int = 110) -> None:
    """A matplotlib figure as PNG at ``path``, atomically."""
    with atomic(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
