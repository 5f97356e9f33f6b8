from __future__ import annotations

import numpy as np
import pytest

from ikmr_cli.evaluate.runner import MotionCache, ik_method, load_clips, retarget
from ikmr_cli.model import features as ft
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.fk import G1Kinematics

KIN = G1Kinematics()


def test_clips_by_id_at_the_model_rate(clips, motions_dir):
    assert [c.id for c in clips] == ["amp_humanoid_run_poses", "amp_humanoid_walk_poses"]
    assert [c.frames for c in clips] == [41, 77] and all(c.motion.fps == ft.MODEL_FPS for c in clips)
    assert len({c.sha256 for c in clips}) == 2
    with pytest.raises(ValueError, match="no motion clips with the ids nope"):
        load_clips(motions_dir / "amass_like", ("nope",))


def test_a_checkpoint_retargets_through_the_one_inference_path(seeded_method, clips):
    """``retarget`` of a checkpoint is ``pipeline.infer.retarget_clips``, and keeps its guard reports."""
    motions = [c.motion for c in clips]
    got = retarget(seeded_method, motions, KIN)
    expect = retarget_clips(seeded_method.model, seeded_method.card, motions, KIN)
    for a, b in zip(got, expect, strict=True):
        np.testing.assert_array_equal(a.dof_pos, b.motion.dof_pos)
    assert seeded_method.guard == [r.guard for r in expect]


def test_cache_round_trip_keyed_on_method_clip_noise_seed(tmp_path, clips):
    ik = ik_method()
    motion = retarget(ik, [clips[0].motion], KIN)[0]
    cache = MotionCache(tmp_path / "c")
    assert cache.get(ik, clips[0].sha256, 0.05, 0) is None
    cache.put(ik, clips[0].sha256, 0.05, 0, motion)
    back = cache.get(ik, clips[0].sha256, 0.05, 0)
    np.testing.assert_array_equal(back.dof_pos, motion.dof_pos)
    assert back.fps == motion.fps and back.source == motion.source
    for other in [(clips[1].sha256, 0.05, 0), (clips[0].sha256, 0.1, 0), (clips[0].sha256, 0.05, 1)]:
        assert cache.get(ik, *other) is None
    assert MotionCache(None).get(ik, clips[0].sha256, 0.05, 0) is None
