"""What one method's clean (noise-free) outputs are like: throughput, smoothness (paper Table 2), seams,
key-body error and pelvis height against the IK teacher (pooled and per clip), the body's vertical
motion (``vertical``: pelvis height range against the scaled source's, flight frames, the ballistic
residual in flight), the guard's verdicts (how many clips the converter would redo by IK), joint
limits, MuJoCo feasibility checks and the frame counts behind them (plausibility), and how much
assistance the tracker needs to play them. Every figure is a ``metrics`` function on the output arrays; figures over
several clips pool the clips (weighted by the samples each per-clip mean is over, or the max for worsts).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.robustness import pooled
from ikmr_cli.evaluate.runner import IK, Clip, Method, retarget
from ikmr_cli.evaluate.vertical import SourceTrack, vertical_measures
from ikmr_cli.physics.checks import PASS, CheckReport, CheckThresholds, check_trajectory
from ikmr_cli.physics.curate import CurationThresholds, curate
from ikmr_cli.physics.tracker import TrackerConfig, TrackStats, track
from ikmr_cli.pipeline.windows import WindowSpec, window_starts
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses
from ikmr_cli.teacher.ik import ik_solver


@dataclass
class Quality:
    """One method's figures on the clean clips (units in the names); ``None`` where a figure does not apply."""

    method: str
    frames: int
    seconds: float
    frames_per_s: float
    mean_acc_rad_s2: float
    mean_jerk_rad_s3: float
    seam_jerk_ratio: float | None
    seam_clips: int
    key_body_mean_cm: float | None
    key_body_p95_cm: float | None
    limit_frame_fraction: float
    limit_worst_rad: float
    checks_passed: float  # fraction of clips passing every check
    check_pass: dict[str, float]  # per check: fraction of clips passing it
    residual_bw_mean: float  # base wrench no floor force could supply (physics.dynamics), mean over frames
    infeasible_frame_fraction: float  # frames whose residual exceeds the dynamic_feasibility threshold
    torque_ok_frame_fraction: float  # frames with every torque (floor forces applied) within its limit
    plausibility: dict[str, float]  # frame counts behind the checks, pooled over every frame (``plausibility``)
    vertical: dict[str, float | int | None]  # pooled vertical-motion figures (``vertical_summary``)
    assist_mean_force_bw: float | None  # tracker figures over the clips whose simulation did not diverge
    assist_peak_force_bw: float | None
    assist_mean_torque_nm: float | None
    track_joint_err_rad: float | None
    track_body_err_m: float | None
    track_diverged: int
    curated_fraction: float  # clips within the finetune curation thresholds (a diverged clip is not)
    fallback_clips: list[str] | None = None  # checkpoints: the clips the guard rejects (the converter redoes them by IK)
    per_clip: dict[str, dict] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def timed_retarget(method: Method, clips: list[Clip], kin: G1Kinematics) -> tuple[list[RobotMotion], float]:
    """Outputs on every clip and the wall time they took (models and solvers built before the clock starts)."""
    if method.kind == IK:
        ik_solver()
    else:
        retarget(method, [clips[0].motion], kin)
    start = time.perf_counter()
    out = retarget(method, [c.motion for c in clips], kin)
    return out, time.perf_counter() - start


def seam_ratio(motion: RobotMotion, window: WindowSpec) -> float | None:
    """Seam jerk ratio at the window seams (mid-overlap) of a clip this long; None with no seam to measure."""
    seams = window_starts(motion.num_frames, window)[1:] + window.overlap // 2
    try:
        return metrics.seam_jerk_ratio(motion.dof_pos, motion.fps, seams.tolist(), window.overlap)
    except ValueError:
        return None


def _track_stats(motion: RobotMotion, cfg: TrackerConfig) -> TrackStats | None:
    """The tracker's stats of one output, None when its simulation diverged."""
    try:
        return track(motion, cfg).stats()
    except RuntimeError:
        return None


def key_bodies(motion: RobotMotion, kin: G1Kinematics) -> np.ndarray:
    """(T, 14, 3) world positions of the G1 key bodies (pelvis, hips, knees, ankles, torso, arms)."""
    return body_poses(motion, kin)[0][:, [kin.body_index(b) for b in kin.spec.key_bodies.values()]]


def plausibility(reports: list[CheckReport], th: CheckThresholds = CheckThresholds()) -> dict[str, float]:
    """Shares of all frames (every clip's, pooled) with two robot geoms interpenetrating deeper than
    ``self_depth``, with no robot geom within the contact band of the floor, and with a geom deeper than
    ``ground_depth`` in it; the standing feet's sliding (cm/s) pooled over every standing step; and the
    share of (frame, foot) pairs that stand."""
    frames = sum(r.num_frames for r in reports)

    def share(name: str) -> float:
        return sum(b - a + 1 for r in reports for a, b in r.result(name).frames) / frames

    standing = [r.series["standing"] for r in reports]
    steps = [int((s[1:] & s[:-1]).sum()) for s in standing]
    slide = sum(r.result("foot_skating").value * n for r, n in zip(reports, steps, strict=True))
    return {
        "self_collision_frames": share("self_collision"),
        "no_floor_contact_frames": float(np.mean(np.concatenate([r.series["floor_dist"] for r in reports])
                                                 > th.contact_band)),
        "penetration_frames": share("ground_penetration"),
        "stance_sliding_cm_s": slide / max(sum(steps), 1),
        "stance_share": float(np.concatenate(standing).mean()),
    }


RANGE_BAND = (0.8, 1.25)  # pelvis height range over the scaled source's that counts as kept


def vertical_summary(per_clip: dict[str, dict], outputs: list[RobotMotion],
                     teacher: list[RobotMotion] | None) -> dict[str, float | int | None]:
    """Pooled vertical figures: flight frames, the ballistic residual (weighted by its frames), the share
    of clips whose pelvis height range is within ``RANGE_BAND`` x the scaled source's (and x its range
    above the floor line), the smallest and largest ratio, and (against a teacher) the 95th percentile
    pelvis height error over every frame."""
    clips = list(per_clip.values())
    ratios = [c["pelvis_range_ratio"] for c in clips if c["pelvis_range_ratio"] is not None]
    floor = [c["floor_range_ratio"] for c in clips if c["floor_range_ratio"] is not None]
    weighted = [(c["ballistic_residual_g"], c["ballistic_frames"]) for c in clips if c["ballistic_frames"]]
    out = {
        "flight_frames": sum(c["flight_frames"] for c in clips),
        "ballistic_residual_g": float(np.average([r for r, _ in weighted], weights=[n for _, n in weighted]))
        if weighted else None,
        "ballistic_frames": sum(n for _, n in weighted),
        "range_ratio_within": float(np.mean([RANGE_BAND[0] <= r <= RANGE_BAND[1] for r in ratios]))
        if ratios else None,
        "range_ratio_min": min(ratios, default=None),
        "range_ratio_max": max(ratios, default=None),
        "floor_range_ratio_within": float(np.mean([RANGE_BAND[0] <= r <= RANGE_BAND[1] for r in floor]))
        if floor else None,
        "pelvis_height_err_p95_cm": None,
    }
    if teacher is not None:
        err = np.concatenate([np.abs(o.root_pos[:, 2] - t.root_pos[:, 2]) for o, t in zip(outputs, teacher, strict=True)])
        out["pelvis_height_err_p95_cm"] = 100.0 * float(np.percentile(err, 95))
    return out


def quality(method: Method, clips: list[Clip], outputs: list[RobotMotion], seconds: float,
            teacher: list[RobotMotion], window: WindowSpec, kin: G1Kinematics,
            curation: CurationThresholds, sources: list[SourceTrack],
            tracker: TrackerConfig = TrackerConfig()) -> Quality:
    """Every clean-output figure of ``method`` (``teacher``: the IK outputs of the same clips; ``sources``:
    each clip's scaled source pelvis heights, ``vertical.source_tracks``)."""
    spec = kin.spec
    frames = [c.frames for c in clips]
    per_clip: dict[str, dict] = {}
    stats, reports, seams = [], [], []
    guards = method.guard if method.kind != IK else [None] * len(clips)
    for clip, out, teach, guard, src in zip(clips, outputs, teacher, guards, sources, strict=True):
        report, st = check_trajectory(out), _track_stats(out, tracker)
        ratio = seam_ratio(out, window)
        reports.append(report)
        stats += [(clip, st)] if st is not None else []
        seams += [ratio] if ratio is not None else []
        per_clip[clip.id] = {
            "frames": clip.frames,
            "mean_acc_rad_s2": metrics.mean_joint_acceleration(out.dof_pos, out.fps),
            "mean_jerk_rad_s3": metrics.mean_joint_jerk(out.dof_pos, out.fps),
            "seam_jerk_ratio": ratio,
            "checks_passed": report.passed,
            "failed_checks": [r.name for r in report.results if r.status != PASS and r.status != "skip"],
            "tracker": st.to_dict() if st is not None else "diverged",
            "stance_share": report.stance_share,
            **vertical_measures(out, report.series, src, None if method.kind == IK else teach),
        }
        if method.kind != IK:
            kb = metrics.key_body_error(key_bodies(out, kin), key_bodies(teach, kin))
            per_clip[clip.id] |= {"key_body_mean_cm": kb.mean_cm, "key_body_p95_cm": kb.p95_cm,
                                  "pelvis_height_cm": 100.0 * float(np.mean(out.root_pos[:, 2] - teach.root_pos[:, 2])),
                                  "guard": guard.to_dict()}
    kb = None
    if method.kind != IK:
        kb = metrics.key_body_error(np.concatenate([key_bodies(o, kin) for o in outputs]),
                                    np.concatenate([key_bodies(t, kin) for t in teacher]))
    limits = metrics.joint_limit_violations(np.concatenate([o.dof_pos for o in outputs]), spec.lower, spec.upper,
                                            tol=CheckThresholds().limit_tol)
    names = [r.name for r in reports[0].results]
    residual = np.concatenate([r.series["residual_bw"] for r in reports])
    records = [{"id": c.id, **s.to_dict()} for c, s in stats]
    tracked = [s for _, s in stats]
    tracked_frames = [c.frames for c, _ in stats]
    return Quality(
        method=method.name,
        frames=sum(frames),
        seconds=seconds,
        frames_per_s=metrics.throughput(sum(frames), seconds),
        mean_acc_rad_s2=pooled([v["mean_acc_rad_s2"] for v in per_clip.values()], [max(f - 2, 1) for f in frames]),
        mean_jerk_rad_s3=pooled([v["mean_jerk_rad_s3"] for v in per_clip.values()], [max(f - 3, 1) for f in frames]),
        seam_jerk_ratio=float(np.mean(seams)) if seams else None,
        seam_clips=len(seams),
        key_body_mean_cm=kb.mean_cm if kb else None,
        key_body_p95_cm=kb.p95_cm if kb else None,
        limit_frame_fraction=limits.frame_fraction,
        limit_worst_rad=limits.worst_excess_rad,
        checks_passed=float(np.mean([r.passed for r in reports])),
        check_pass={n: float(np.mean([r.result(n).status == PASS for r in reports])) for n in names},
        residual_bw_mean=float(residual.mean()),
        infeasible_frame_fraction=float((residual > CheckThresholds().residual_bw).mean()),
        torque_ok_frame_fraction=float(np.concatenate(
            [(np.abs(r.series["torque"]) <= spec.effort_limit).all(axis=1) for r in reports]).mean()),
        plausibility=plausibility(reports),
        vertical=vertical_summary(per_clip, outputs, None if method.kind == IK else teacher),
        assist_mean_force_bw=pooled([s.mean_force_bw for s in tracked], tracked_frames) if tracked else None,
        assist_peak_force_bw=max((s.peak_force_bw for s in tracked), default=None),
        assist_mean_torque_nm=pooled([s.mean_torque for s in tracked], tracked_frames) if tracked else None,
        track_joint_err_rad=pooled([s.mean_joint_err for s in tracked], tracked_frames) if tracked else None,
        track_body_err_m=pooled([s.mean_body_err for s in tracked], tracked_frames) if tracked else None,
        track_diverged=len(clips) - len(tracked),
        curated_fraction=len(curate(records, curation).kept) / len(clips),
        fallback_clips=None if method.kind == IK else [c.id for c, g in zip(clips, guards, strict=True) if not g.ok],
        per_clip=per_clip,
    )
