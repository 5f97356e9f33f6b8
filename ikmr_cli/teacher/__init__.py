"""The optimisation retargeter (mink IK): the training-pair teacher and the baseline, plus the
paper's direct joint mapping as a second, cheap reference."""

from __future__ import annotations

from ikmr_cli.teacher.direct import retarget_direct
from ikmr_cli.teacher.ik import IKConfig, retarget_ik

__all__ = ["IKConfig", "retarget_direct", "retarget_ik"]
