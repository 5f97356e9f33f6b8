from __future__ import annotations

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.quality import key_bodies, quality, seam_ratio, timed_retarget
from ikmr_cli.evaluate.runner import ik_method
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.physics.curate import CurationThresholds
from ikmr_cli.physics.tracker import track
from ikmr_cli.robot.fk import G1Kinematics

KIN = G1Kinematics()


def test_seam_ratio_only_where_there_is_a_seam(clips, seeded_method):
    window = seeded_method.window
    short, long = timed_retarget(seeded_method, clips, KIN)[0]
    assert seam_ratio(short, window) is None  # 41 frames: one window
    assert seam_ratio(long, window) == metrics.seam_jerk_ratio(long.dof_pos, 30.0, [56], 16)


def test_figures_are_the_metrics_on_the_outputs(clips, seeded_method):
    ik = ik_method()
    teacher, ik_s = timed_retarget(ik, clips, KIN)
    outputs, s = timed_retarget(seeded_method, clips, KIN)
    keep_all = CurationThresholds(*(1e9,) * 5)
    q = quality(seeded_method, clips, outputs, s, teacher, seeded_method.window, KIN, keep_all)
    qi = quality(ik, clips, teacher, ik_s, teacher, seeded_method.window, KIN, keep_all)
    assert q.frames == 118 and q.frames_per_s == 118 / s and qi.key_body_mean_cm is None
    for clip, out in zip(clips, outputs, strict=True):
        per = q.per_clip[clip.id]
        assert per["mean_jerk_rad_s3"] == metrics.mean_joint_jerk(out.dof_pos, 30.0)
        assert per["checks_passed"] == check_trajectory(out).passed
        stats = track(out).stats().to_dict()
        assert {k: v for k, v in per["tracker"].items() if k != "realtime_factor"} == \
            {k: v for k, v in stats.items() if k != "realtime_factor"}
    jerk = np.concatenate([np.abs(metrics.finite_difference(o.dof_pos, 30.0, 3)).ravel() for o in outputs])
    assert np.isclose(q.mean_jerk_rad_s3, jerk.mean())  # pooled over clips = one mean over every sample
    kb = metrics.key_body_error(np.concatenate([key_bodies(o, KIN) for o in outputs]),
                                np.concatenate([key_bodies(t, KIN) for t in teacher]))
    assert (q.key_body_mean_cm, q.key_body_p95_cm) == (kb.mean_cm, kb.p95_cm)
    assert q.limit_frame_fraction == 0.0  # outputs are clamped into the limits, as convert writes them
    assert 0.0 <= q.checks_passed <= 1.0 and set(q.check_pass) >= {"joint_limits", "foot_skating"}
    assert q.curated_fraction == 1.0 and q.assist_peak_force_bw <= 1.5 + 1e-9
    # dynamic feasibility: the residual series of the same checks, pooled over every frame
    residual = np.concatenate([check_trajectory(o).series["residual_bw"] for o in outputs])
    assert np.isclose(q.residual_bw_mean, residual.mean())
    assert q.infeasible_frame_fraction == (residual > 0.05).mean() and 0.0 <= q.torque_ok_frame_fraction <= 1.0
