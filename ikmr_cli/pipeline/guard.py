"""The guard: is the network's output for a clip trustworthy, or should the clip be redone by IK?

Three measures per clip, all recorded in the manifest:

- ``outlier_share``: the share of the clip's input values (frames x feature channels) more than
  ``z_limit`` standard deviations from the training set's mean (the checkpoint's normalisation). Inputs
  the network never saw in training are where it fails (a wrong up axis, a rig read wrongly).
- ``key_body_m``: the mean distance between the network's key bodies (after grounding) and the scaled
  human keypoints, the very targets the IK teacher tracks. It catches an output that is wrong for any
  reason (floating, tumbling, limbs crossed), including inputs that look in range.
- ``height_range_ratio``: the pelvis's height range over the scaled source pelvis's (``height_range``),
  on clips whose source pelvis rises and falls by at least ``min_source_range_m`` (a walk's few
  centimetres would make the ratio noise). The key-body distance is a mean over bodies and frames, so
  a clip whose rises and flights were flattened (a run turned into a shuffle, a jump into a hop) can
  keep it small; its height range cannot. Only too small a range fails: the teacher itself crouches
  deeper than the scaled source (up to 1.7x its range), and where the robot cannot follow a deep
  duck or bend (the teacher's track departs 10-18 cm from the source's there) a height-track error
  would reject clips that IK does no better. It is judged on the written (refined) output, the other
  two on the network's own.

A clip fails when any exceeds its limit. The limits were set from the held-out real clips of
docs/evaluation (see docs/model.md, "The guard").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from ikmr_cli.jit import JIT
from ikmr_cli.model.features import FeatureNorm
from ikmr_cli.teacher.scaling import KEY_LINKS


@dataclass(frozen=True)
class GuardConfig:
    """Limits of the two measures (see the module docstring)."""

    z_limit: float = 6.0  # standard deviations from the training mean that count as out of range
    max_outlier_share: float = 0.02  # of the clip's input values
    max_key_body_m: float = 0.15  # mean key-body distance to the teacher's targets
    min_height_range_ratio: float = 0.5  # pelvis height range over the scaled source's, below which a clip fails
    min_source_range_m: float = 0.10  # scaled source pelvis range below which the ratio is not judged


@dataclass(frozen=True)
class GuardReport:
    """One clip's measures and, when it fails, why (one line)."""

    outlier_share: float
    key_body_m: float
    height_range_ratio: float | None  # None: the source's range is below ``min_source_range_m``
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.reason is None

    def to_dict(self) -> dict:
        return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def outlier_share(xa: np.ndarray, norm: FeatureNorm, z_limit: float) -> float:
    """Share of the input values (T, HUMAN_DIM) more than ``z_limit`` training stds from the mean (a numpy
    float: the report rounds it as numpy rounds)."""
    xa = np.ascontiguousarray(xa)
    if not xa.size:
        return 0.0
    return np.float64(_beyond(xa.reshape(len(xa), -1), norm.mean_a, norm.std_a, z_limit) / xa.size)


@njit(**JIT)
def _beyond(x: np.ndarray, mean: np.ndarray, std: np.ndarray, limit: float) -> int:
    """How many values of x (T, C) lie more than ``limit`` stds ``std`` (C,) from ``mean`` (C,), in float64."""
    count = 0
    for t in range(x.shape[0]):
        for c in range(x.shape[1]):
            count += abs((np.float64(x[t, c]) - mean[c]) / std[c]) > limit
    return count


def key_body_distance(body_pos_w: np.ndarray, body_names: tuple[str, ...] | list[str], targets: np.ndarray) -> float:
    """Mean distance (m) between the key bodies of a G1 trajectory (body positions (T, B, 3)) and the
    scaled human keypoints (T, K, 3, ``teacher.scaling.keypoint_targets``)."""
    index = np.array([list(body_names).index(b) for b in KEY_LINKS], dtype=np.int64)
    out = np.empty((len(targets), len(index)), np.result_type(body_pos_w, targets))
    _distances(np.ascontiguousarray(body_pos_w), index, np.ascontiguousarray(targets), out)
    return float(out.mean())


@njit(**JIT)
def _distances(pos: np.ndarray, index: np.ndarray, targets: np.ndarray, out: np.ndarray) -> None:
    """Distances ``out`` (T, K) between the bodies ``index`` (K,) of ``pos`` (T, B, 3) and ``targets``
    (T, K, 3): the length of their difference summed as ``human.canonical.norm`` sums it (x^2 + y^2 + z^2),
    in the two dtypes' common one."""
    for t in range(pos.shape[0]):
        for k in range(len(index)):
            b = index[k]
            dx = pos[t, b, 0] - targets[t, k, 0]
            dy = pos[t, b, 1] - targets[t, k, 1]
            dz = pos[t, b, 2] - targets[t, k, 2]
            out[t, k] = math.sqrt(dx * dx + dy * dy + dz * dz)


def height_range(z: np.ndarray) -> float:
    """A height track's range (m): its 99th percentile minus its 1st (a glitch frame does not count)."""
    if not np.size(z):
        return 0.0
    ordered = np.sort(np.ravel(z))
    return float(_percentile(ordered, 99) - _percentile(ordered, 1))


def _percentile(ordered: np.ndarray, q: int) -> np.floating:
    """``np.percentile(values, q)`` (linear) of the sorted ``ordered`` (N,), in its dtype: numpy's
    virtual index, neighbours and interpolation, the same operations on the same scalars (numpy's call
    costs 30 us of bookkeeping a track)."""
    if np.isnan(ordered[-1]):
        return ordered[-1]
    virtual = (len(ordered) - 1) * (q / 100)
    below = math.floor(virtual)
    below, above = (-1, -1) if virtual >= len(ordered) - 1 else (below, below + 1)
    a, b, t = ordered[below], ordered[above], virtual - below
    step = b - a
    return b - step * (1 - t) if t >= 0.5 else a + step * t


def height_range_ratio(body_pos_w: np.ndarray, body_names: tuple[str, ...] | list[str], targets: np.ndarray,
                       min_source_range_m: float) -> float | None:
    """The pelvis's height range over the scaled source pelvis's (positions as in ``key_body_distance``;
    the pelvis is the first keypoint), None when the source's range is below ``min_source_range_m``."""
    source = height_range(targets[:, 0, 2])
    if source < min_source_range_m:
        return None
    return height_range(body_pos_w[:, list(body_names).index(KEY_LINKS[0]), 2]) / source


def assess(xa: np.ndarray, norm: FeatureNorm, body_pos_w: np.ndarray, body_names: tuple[str, ...] | list[str],
           targets: np.ndarray, cfg: GuardConfig = GuardConfig(), written_pos_w: np.ndarray | None = None
           ) -> GuardReport:
    """The measures of one clip and the verdict. ``written_pos_w``: the body positions of what is
    written (default ``body_pos_w``), on which the height range is judged: a clip is flattened when its
    output is, and the refinement's pelvis rows restore rises the network alone leaves low (synthetic
    squats: 0.38-0.49x unrefined, 0.74-0.79x written)."""
    share = outlier_share(xa, norm, cfg.z_limit)
    dist = key_body_distance(body_pos_w, body_names, targets)
    ratio = height_range_ratio(body_pos_w if written_pos_w is None else written_pos_w, body_names, targets,
                               cfg.min_source_range_m)
    reasons = []
    if share > cfg.max_outlier_share:
        reasons.append(f"{100 * share:.1f} % of the inputs lie beyond {cfg.z_limit:g} sigma of the training data "
                       f"(limit {100 * cfg.max_outlier_share:g} %)")
    if dist > cfg.max_key_body_m:
        reasons.append(f"key bodies {100 * dist:.1f} cm from the scaled human keypoints "
                       f"(limit {100 * cfg.max_key_body_m:g} cm)")
    if ratio is not None and ratio < cfg.min_height_range_ratio:
        reasons.append(f"pelvis height range {ratio:.2f}x the scaled source's: flattened "
                       f"(limit {cfg.min_height_range_ratio:g}x)")
    return GuardReport(share, dist, ratio, "; ".join(reasons) or None)
