from __future__ import annotations

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.quality import key_bodies, quality, seam_ratio, timed_retarget
from ikmr_cli.evaluate.runner import ik_method
from ikmr_cli.evaluate.vertical import flight_frames, source_tracks
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.physics.curate import CurationThresholds
from ikmr_cli.physics.tracker import track
from ikmr_cli.pipeline.guard import height_range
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
    sources = source_tracks([c.motion for c in clips])
    q = quality(seeded_method, clips, outputs, s, teacher, seeded_method.window, KIN, keep_all, sources)
    qi = quality(ik, clips, teacher, ik_s, teacher, seeded_method.window, KIN, keep_all, sources)
    assert q.frames == 118 and q.frames_per_s == 118 / s and qi.key_body_mean_cm is None
    for clip, out in zip(clips, outputs, strict=True):
        per = q.per_clip[clip.id]
        assert per["mean_jerk_rad_s3"] == metrics.mean_joint_jerk(out.dof_pos, 30.0)
        report = check_trajectory(out)
        assert per["checks_passed"] == report.passed and per["stance_share"] == report.stance_share
        # vertical motion: MuJoCo's sole heights, the source's pelvis track, the teacher's pelvis
        assert per["flight_frames"] == flight_frames(report.series["sole_height"]).sum()
        src = sources[clips.index(clip)]
        assert per["source_pelvis_range_m"] == height_range(src.height)
        assert per["floor_range_ratio"] == height_range(out.root_pos[:, 2]) / height_range(src.floor_height)
        assert per["pelvis_range_ratio"] == height_range(out.root_pos[:, 2]) / per["source_pelvis_range_m"]
        assert "pelvis_height_err_p95_cm" not in qi.per_clip[clip.id]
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
    # plausibility: the same checks' frames, pooled
    reports = [check_trajectory(o) for o in outputs]
    standing = np.concatenate([r.series["standing"] for r in reports])
    assert q.plausibility["stance_share"] == standing.mean()
    assert q.plausibility["self_collision_frames"] == sum(
        b - a + 1 for r in reports for a, b in r.result("self_collision").frames) / 118
    err = np.concatenate([np.abs(o.root_pos[:, 2] - t.root_pos[:, 2]) for o, t in zip(outputs, teacher, strict=True)])
    assert q.vertical["pelvis_height_err_p95_cm"] == 100 * np.percentile(err, 95)
    assert qi.vertical["pelvis_height_err_p95_cm"] is None
    assert q.vertical["flight_frames"] == sum(q.per_clip[c.id]["flight_frames"] for c in clips)
