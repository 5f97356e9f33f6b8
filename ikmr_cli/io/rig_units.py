"""The length unit of a rig file: metres per file unit, detected from the skeleton's size.

BVH files state no unit, and writers use metres, centimetres, millimetres, inches or the CMU/Acclaim
unit. People differ in size far less than these units do, so the unit is the one that brings the
skeleton's head-to-ankle bone path nearest the SMPL mean skeleton's; a joint map's ``unit_scale`` (or
an ASF's own ``length`` statement) overrides the detection.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ikmr_cli.io.naming import JOINT_INDEX
from ikmr_cli.io.read_errors import MotionReadError
from ikmr_cli.io.source_motion import SourceMotion

CMU_UNIT_M = 0.0254 / 0.45  # CMU/Acclaim length unit: inches times 0.45 (0.056444 m)
UNITS_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": CMU_UNIT_M}
SMPL_HEAD_TO_ANKLE_M = 1.50  # bone-path length head -> neck -> spine -> pelvis -> hip -> knee -> ankle
# A skeleton passes as a person when its head-to-ankle path, in the detected unit, is this many times SMPL's.
PERSON_SCALE_RANGE = (0.6, 2.2)


def path_length(parents: np.ndarray, offsets: np.ndarray, a: int, b: int) -> float:
    """Sum of bone lengths on the tree path between joints a and b."""
    def up(k: int) -> list[int]:
        chain = [k]
        while parents[chain[-1]] >= 0:
            chain.append(int(parents[chain[-1]]))
        return chain
    ua, ub = up(a), up(b)
    common = set(ua) & set(ub)
    bones = [k for k in ua + ub if k not in common]
    return float(np.linalg.norm(offsets[bones], axis=1).sum())


def detect_unit(path: Path, height: float) -> float:
    """Metres per file unit from the head-to-ankle bone path: the unit of UNITS_M that makes it closest
    to the SMPL mean skeleton's (a person of PERSON_SCALE_RANGE times that passes)."""
    if not np.isfinite(height) or height <= 0:
        raise MotionReadError(f"{path}: degenerate skeleton (head-to-ankle length {height:g})")
    name = min(UNITS_M, key=lambda u: abs(np.log(height * UNITS_M[u] / SMPL_HEAD_TO_ANKLE_M)))
    ratio = height * UNITS_M[name] / SMPL_HEAD_TO_ANKLE_M
    low, high = PERSON_SCALE_RANGE
    if not low <= ratio <= high:
        raise MotionReadError(f"{path}: cannot tell the length unit from a head-to-ankle length of {height:g} "
                              "file units; set unit_scale (metres per unit) in a --joint-map file")
    return UNITS_M[name]


def source_unit(path: Path, src: SourceMotion, idx: np.ndarray) -> float:
    """Metres per file unit of a rig whose SMPL joint j is source joint ``idx[j]`` (:func:`detect_unit`)."""
    head, ankle = idx[JOINT_INDEX["head"]], idx[JOINT_INDEX["left_ankle"]]
    return detect_unit(path, path_length(src.parents, src.offsets, head, ankle))
