"""The optimisation retargeter (mink IK): the training-pair teacher and the baseline, plus the
paper's direct joint mapping as a second, cheap reference.

The public names load on first use, so that ``teacher.parallel`` (imported by every pool worker)
does not pull in mink and torch before a worker needs them.
"""

from __future__ import annotations

import importlib

_EXPORTS = {"IKConfig": "ik", "retarget_ik": "ik", "retarget_direct": "direct"}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
