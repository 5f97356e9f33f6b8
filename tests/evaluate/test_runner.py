from __future__ import annotations

import numpy as np
import pytest
import torch

from ikmr_cli.evaluate.runner import MotionCache, ik_method, ikmr_motions, load_clips, retarget
from ikmr_cli.model import features as ft
from ikmr_cli.pipeline.stitch import stitch
from ikmr_cli.pipeline.windows import cut_windows
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.post import clamp_to_limits, ground_align

KIN = G1Kinematics()


def test_clips_by_id_at_the_model_rate(clips, motions_dir):
    assert [c.id for c in clips] == ["amp_humanoid_run_poses", "amp_humanoid_walk_poses"]
    assert [c.frames for c in clips] == [41, 77] and all(c.motion.fps == ft.MODEL_FPS for c in clips)
    assert len({c.sha256 for c in clips}) == 2
    with pytest.raises(ValueError, match="no motion clips with the ids nope"):
        load_clips(motions_dir / "amass_like", ("nope",))


def test_ikmr_motions_are_the_converters_steps(seeded_method, clips):
    """Windows -> transfer -> overlap blend -> decode -> limits -> ground, one clip by hand."""
    motion = clips[1].motion
    window = seeded_method.window
    xa = torch.from_numpy(cut_windows(ft.human_features(motion), window))
    sa = torch.as_tensor(motion.offsets, dtype=torch.float32).expand(len(xa), -1, -1)
    with torch.no_grad():
        yb = seeded_method.model.transfer(xa, sa).numpy()
    assert len(yb) == 2  # 77 frames: two windows and one seam
    expect = ground_align(clamp_to_limits(ft.decode_robot(stitch(yb, 77, window), ft.HumanRoot.of(motion), KIN.spec), KIN.spec), KIN)
    got = ikmr_motions(seeded_method.model, window, [motion], KIN)[0]
    np.testing.assert_allclose(got.dof_pos, expect.dof_pos, atol=1e-5)
    np.testing.assert_allclose(got.root_pos, expect.root_pos, atol=1e-5)


def test_batching_across_clips_changes_nothing(seeded_method, clips):
    motions = [c.motion for c in clips]
    together = ikmr_motions(seeded_method.model, seeded_method.window, motions, KIN, batch=1024)
    one_by_one = ikmr_motions(seeded_method.model, seeded_method.window, motions, KIN, batch=1)
    for a, b in zip(together, one_by_one, strict=True):
        np.testing.assert_allclose(a.dof_pos, b.dof_pos, atol=1e-5)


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
