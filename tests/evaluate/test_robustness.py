from __future__ import annotations

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.robustness import key_joint_positions, noisy_root, robustness, robustness_point
from ikmr_cli.evaluate.runner import MotionCache, ik_method, retarget
from ikmr_cli.robot.fk import G1Kinematics

KIN = G1Kinematics()


def test_noise_is_seeded_per_clip_and_std(clips):
    m = clips[1].motion
    assert noisy_root(m, 0.0, 0, "a") is m
    a, b = noisy_root(m, 0.05, 0, "a"), noisy_root(m, 0.05, 0, "a")
    np.testing.assert_array_equal(a.root_pos, b.root_pos)
    assert not np.array_equal(a.root_pos, noisy_root(m, 0.05, 0, "b").root_pos)
    assert not np.array_equal(a.root_pos, noisy_root(m, 0.05, 1, "a").root_pos)
    np.testing.assert_array_equal(a.quats, m.quats)  # only the root translation is perturbed
    assert abs((a.root_pos - m.root_pos).std() - 0.05) < 0.01


def test_akte_and_mkja_are_the_metrics_on_the_outputs(clips, seeded_method, tmp_path):
    ik = ik_method()
    clean = retarget(ik, [c.motion for c in clips], KIN)
    cache = MotionCache(tmp_path / "cache")
    point = robustness_point(ik, clips, clean, 0.02, KIN, cache, seed=3)
    for clip, ref in zip(clips, clean, strict=True):
        noisy = retarget(ik, [noisy_root(clip.motion, 0.02, 3, clip.id)], KIN)[0]
        ref_pos, pos = key_joint_positions(ref, KIN), key_joint_positions(noisy, KIN)
        assert point.per_clip[clip.id]["akte_m"] == metrics.akte(ref_pos, pos) > 0
        assert point.per_clip[clip.id]["mkja"] == metrics.mkja(pos, 30.0)
    frames = np.array([41, 77])
    akte = [point.per_clip[c.id]["akte_m"] for c in clips]
    assert np.isclose(point.akte_m, np.average(akte, weights=frames))
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2
    again = robustness_point(ik, clips, clean, 0.02, KIN, cache, seed=3)  # from the cache
    assert again.akte_m == point.akte_m and again.mkja == point.mkja


def test_sweep_covers_every_method_and_noise(clips, seeded_method):
    methods = [ik_method(), seeded_method]
    clean = {m.name: retarget(m, [c.motion for c in clips], KIN) for m in methods}
    points = robustness(methods, clips, clean, [0.05, 0.0], KIN, MotionCache(None), progress=False)
    assert [(p.method, p.noise) for p in points] == [(m.name, s) for m in methods for s in (0.0, 0.05)]
    zero = [p for p in points if p.noise == 0.0]
    assert all(p.akte_m == 0.0 for p in zero)  # the clean output against itself
    assert all(p.akte_m > 0 for p in points if p.noise > 0)
