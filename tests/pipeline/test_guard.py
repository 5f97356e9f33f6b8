"""The guard's pelvis height check (pipeline/guard.py): a flattened clip is caught like any other."""

from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.human import canonical
from ikmr_cli.model import features as ft
from ikmr_cli.pipeline import guard
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.teacher.scaling import KEY_LINKS

KIN = G1Kinematics()
PELVIS = list(KIN.body_names).index(KEY_LINKS[0])


def _hop(height: float, frames: int = 90) -> np.ndarray:
    """A pelvis height track (frames,): standing at 0.75 m, one 0.5 s hop ``height`` m up in the middle."""
    t = np.arange(frames) / 30.0
    return 0.75 + height * np.clip(np.sin(np.pi * (t - 1.25) / 0.5), 0.0, None) * ((t > 1.25) & (t < 1.75))


def _bodies(pelvis_z: np.ndarray) -> np.ndarray:
    bodies = np.zeros((len(pelvis_z), len(KIN.body_names), 3))
    bodies[:, PELVIS, 2] = pelvis_z
    return bodies


def _assess(source_z: np.ndarray, pelvis_z: np.ndarray, written_z: np.ndarray | None = None) -> guard.GuardReport:
    targets = np.zeros((len(source_z), len(KEY_LINKS), 3))
    targets[:, 0, 2] = source_z
    norm = ft.FeatureNorm.identity()
    written = None if written_z is None else _bodies(written_z)
    return guard.assess(np.zeros((len(source_z), ft.HUMAN_DIM)), norm, _bodies(pelvis_z), KIN.body_names, targets,
                        written_pos_w=written)


def test_the_compiled_measures_are_numpys_to_the_bit():
    """The outlier share, the key-body distance and the height range give what their numpy formulas give
    (the share of |x - mean| / std over the limit; the mean of ``canonical.norm`` of the key bodies'
    differences; ``np.percentile``'s 99th less its 1st, in the track's dtype)."""
    rng = np.random.default_rng(6)
    xa = (rng.normal(size=(50, ft.HUMAN_DIM)) * 3.0).astype(np.float32)
    norm = ft.FeatureNorm(rng.normal(size=ft.HUMAN_DIM), rng.uniform(0.5, 2.0, ft.HUMAN_DIM), np.zeros(ft.ROBOT_DIM),
                          np.ones(ft.ROBOT_DIM))
    z = (xa.astype(np.float64) - norm.mean_a) / norm.std_a
    share = guard.outlier_share(xa, norm, 2.5)
    assert share == np.count_nonzero(np.abs(z) > 2.5) / z.size and isinstance(share, np.float64)
    pos = rng.normal(size=(50, len(KIN.body_names), 3)).astype(np.float32)
    targets = rng.normal(size=(50, len(KEY_LINKS), 3))
    index = [list(KIN.body_names).index(b) for b in KEY_LINKS]
    want = float(canonical.norm(pos[:, index] - targets).mean())
    assert guard.key_body_distance(pos, KIN.body_names, targets) == want
    for n, dtype in [(1, np.float32), (2, np.float64), (101, np.float32), (360, np.float64), (377, np.float32)]:
        z = rng.normal(0.75, 0.1, n).astype(dtype)
        assert guard.height_range(z) == float(np.percentile(z, 99) - np.percentile(z, 1))


def test_height_range_ignores_a_glitch_frame():
    z = np.linspace(0.0, 1.0, 201)
    assert guard.height_range(z) == pytest.approx(0.98)
    z[100] = 50.0
    assert guard.height_range(z) == pytest.approx(0.98, abs=0.01)


def test_a_flattened_hop_fails_and_a_kept_one_passes():
    source = _hop(0.4)
    kept = _assess(source, _hop(0.35) - 0.05)  # 5 cm lower throughout, 0.88x the rise: fine
    assert kept.ok and kept.height_range_ratio == pytest.approx(guard.height_range(_hop(0.35)) /
                                                                guard.height_range(source))
    flat = _assess(source, _hop(0.1))  # a quarter of the rise
    assert not flat.ok and flat.height_range_ratio == pytest.approx(0.25, abs=0.01)
    assert "pelvis height range 0.25x the scaled source's" in flat.reason
    assert flat.to_dict()["height_range_ratio"] == round(flat.height_range_ratio, 5)


def test_the_height_range_is_judged_on_what_is_written():
    """The network's own pelvis flattened, the written (refined) one keeping the rise: the clip passes;
    the other way round it fails."""
    source = _hop(0.4)
    restored = _assess(source, _hop(0.1), written_z=_hop(0.35))
    assert restored.ok and restored.height_range_ratio == pytest.approx(guard.height_range(_hop(0.35)) /
                                                                        guard.height_range(source))
    assert not _assess(source, _hop(0.35), written_z=_hop(0.1)).ok


def test_calm_clips_are_not_judged_by_their_height_range():
    # A walk's pelvis bobs 3 cm: a flat output is not rejected for it (the ratio would be noise).
    t = np.arange(90) / 30.0
    source = 0.75 + 0.015 * np.sin(2 * np.pi * 2 * t)
    report = _assess(source, np.full(90, 0.74))
    assert report.ok and report.height_range_ratio is None


def test_the_teachers_real_jump_passes_and_the_same_jump_flattened_fails(motions_dir):
    """CMU 131_08 (jump, stop): the IK teacher's output keeps the jump; the same output with its pelvis
    height squeezed to 0.3x about its median (a jump turned into a hop) is rejected."""
    from dataclasses import replace

    from ikmr_cli.human.resample import resample
    from ikmr_cli.io.readers import read_motion
    from ikmr_cli.pipeline.infer import prepare_clip
    from ikmr_cli.robot.post import body_poses
    from ikmr_cli.teacher import retarget_ik

    human = resample(read_motion(motions_dir / "amass_like" / "cmu_131_08_poses.npz"), 30.0)
    clip = prepare_clip(human)
    teacher = retarget_ik(human)
    norm = ft.FeatureNorm.identity()

    def judged(motion):
        return guard.assess(np.zeros_like(clip.xa), norm, body_poses(motion, KIN)[0], KIN.body_names, clip.targets)

    kept = judged(teacher)
    assert guard.height_range(clip.targets[:, 0, 2]) > 0.3  # the scaled source jumps
    assert kept.ok and kept.height_range_ratio > 0.8
    z = teacher.root_pos[:, 2]
    flat = judged(replace(teacher, root_pos=np.column_stack([teacher.root_pos[:, :2],
                                                             np.median(z) + 0.3 * (z - np.median(z))])))
    assert not flat.ok and flat.height_range_ratio == pytest.approx(0.3 * kept.height_range_ratio, rel=0.02)
