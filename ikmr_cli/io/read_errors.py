"""The errors every format reader raises, and the dataset files that hold no motion.

Below ``io.readers`` (which imports the format readers on first use) and every format reader, so no
reader imports the dispatcher that imports it.
"""

from __future__ import annotations

from pathlib import Path

from ikmr_cli.errors import InputError, Skipped


class MotionReadError(InputError):
    """A motion file that cannot be read; the message is one line naming the file and the problem."""


class NotAMotion(Skipped):
    """A dataset file that holds no motion (``*_stagei.npz``, ``shape.npz``): skip it with a notice."""


def is_shape_file(path: str | Path) -> bool:
    """AMASS body-shape files that sit beside the motions: ``*_stagei.npz`` and ``shape.npz``."""
    name = Path(path).name.lower()
    return name == "shape.npz" or name.endswith("_stagei.npz")
