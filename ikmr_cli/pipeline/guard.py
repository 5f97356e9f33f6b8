"""The guard: is the network's output for a clip trustworthy, or should the clip be redone by IK?

Two measures per clip, both recorded in the manifest:

- ``outlier_share``: the share of the clip's input values (frames x feature channels) more than
  ``z_limit`` standard deviations from the training set's mean (the checkpoint's normalisation). Inputs
  the network never saw in training are where it fails (a wrong up axis, a rig read wrongly).
- ``key_body_m``: the mean distance between the network's key bodies (after grounding) and the scaled
  human keypoints, the very targets the IK teacher tracks. It catches an output that is wrong for any
  reason (floating, tumbling, limbs crossed), including inputs that look in range.

A clip fails when either exceeds its limit. The limits were set from the held-out real clips of
docs/evaluation (see docs/model.md, "The guard").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ikmr_cli.model.features import FeatureNorm
from ikmr_cli.teacher.scaling import KEY_LINKS


@dataclass(frozen=True)
class GuardConfig:
    """Limits of the two measures (see the module docstring)."""

    z_limit: float = 6.0  # standard deviations from the training mean that count as out of range
    max_outlier_share: float = 0.02  # of the clip's input values
    max_key_body_m: float = 0.15  # mean key-body distance to the teacher's targets


@dataclass(frozen=True)
class GuardReport:
    """One clip's measures and, when it fails, why (one line)."""

    outlier_share: float
    key_body_m: float
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.reason is None

    def to_dict(self) -> dict:
        return {k: (round(v, 5) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def outlier_share(xa: np.ndarray, norm: FeatureNorm, z_limit: float) -> float:
    """Share of the input values (T, HUMAN_DIM) more than ``z_limit`` training stds from the mean."""
    z = (np.asarray(xa, dtype=np.float64) - norm.mean_a) / norm.std_a
    return float(np.mean(np.abs(z) > z_limit)) if z.size else 0.0


def key_body_distance(body_pos_w: np.ndarray, body_names: tuple[str, ...] | list[str], targets: np.ndarray) -> float:
    """Mean distance (m) between the key bodies of a G1 trajectory (body positions (T, B, 3)) and the
    scaled human keypoints (T, K, 3, ``teacher.scaling.keypoint_targets``)."""
    index = [list(body_names).index(b) for b in KEY_LINKS]
    return float(np.linalg.norm(body_pos_w[:, index] - targets, axis=-1).mean())


def assess(xa: np.ndarray, norm: FeatureNorm, body_pos_w: np.ndarray, body_names: tuple[str, ...] | list[str],
           targets: np.ndarray, cfg: GuardConfig = GuardConfig()) -> GuardReport:
    """Both measures of one clip and the verdict."""
    share = outlier_share(xa, norm, cfg.z_limit)
    dist = key_body_distance(body_pos_w, body_names, targets)
    reasons = []
    if share > cfg.max_outlier_share:
        reasons.append(f"{100 * share:.1f} % of the inputs lie beyond {cfg.z_limit:g} sigma of the training data "
                       f"(limit {100 * cfg.max_outlier_share:g} %)")
    if dist > cfg.max_key_body_m:
        reasons.append(f"key bodies {100 * dist:.1f} cm from the scaled human keypoints "
                       f"(limit {100 * cfg.max_key_body_m:g} cm)")
    return GuardReport(share, dist, "; ".join(reasons) or None)
