"""Frame counts of the plausible-outputs issue on a held-out tree: the IK teacher, a checkpoint refined
(the converter's default) and unrefined (`convert --no-refine`), side by side.

Per method, pooled over every frame of every clip (``ikmr validate``'s checks, which agree with
MuJoCo's own contacts: tests/physics/test_checks.py):
- frames with two robot geoms interpenetrating deeper than 1 cm (``self_collision``);
- frames with no robot geom within 3 cm of the floor (the contact band), and clips passing ``floating``;
- frames with a geom more than 1 cm in the floor, and clips passing ``ground_penetration``;
- stance-foot sliding: ``foot_skating`` pooled over the clips' contact steps (cm/s).

- the dynamic-feasibility measure: mean residual (body weights) and frames above ``residual_bw``.

    python scripts/plausibility.py /work/data/heldout models/ikmr_g1.safetensors [--cache DIR] [--ablation]

``--ablation`` adds the checkpoint under the refinement's settings one change at a time, from the
session-6 refinement (no target smoothing, steps low-passed over 1 frame, no swing row, no balance)
through sessions 7's and 8's defaults to today's, each with its key-body distance to the teacher. ``--strides`` adds the refinement with its
smoothed steps solved on every frame, every 2nd (the default) and every 3rd, and a longer variant.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ikmr_cli import metrics
from ikmr_cli.evaluate.quality import key_bodies
from ikmr_cli.evaluate.runner import MotionCache, checkpoint_method, ik_method, load_clips, retarget
from ikmr_cli.physics.checks import CheckThresholds, check_trajectory
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.balance import BalanceConfig
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine import RefineConfig

# Session 8's default: arm steps of 0.1 rad, corrections low-passed where they change by 0.1 rad a frame, no cap
# on the refined joints' (and the root's) steps.
SESSION8 = RefineConfig(max_change_step=0.1, max_arm_step=0.1, max_joint_step=float("inf"))
# Session 7's default: every frame solved, the swing row from 6-9 cm of ankle lift with 4 cm clearance, balance
# in single support only. The ablations below start from it (session 7) or end at today's default (session 9).
SESSION7 = replace(SESSION8, coarse_stride=1, clearance_swing=0.04, swing_lift=(0.06, 0.09),
                   balance=BalanceConfig(double=0.0, size=0.1))
PRICE7 = BalanceConfig(size=0.1)  # session 7's price of the balance shift
OLD = replace(SESSION7, goal_smooth=0.0, smooth_frames=1.0, swing=0.0, balance=None)
ABLATION = {
    "session-6 refinement": OLD,
    "+ targets and steps low-passed (2 frames)": replace(OLD, goal_smooth=2.0, smooth_frames=2.0),
    "+ swing soles off the floor": replace(OLD, goal_smooth=2.0, smooth_frames=2.0, swing=2.0),
    "+ balance, one pass": replace(SESSION7, balance_passes=1),
    "+ balance, two passes (session 7's default)": SESSION7,
    "+ smoothed steps on every 2nd frame": replace(SESSION7, coarse_stride=2),
    "+ balance in double support": replace(SESSION7, coarse_stride=2, balance=PRICE7),
    "+ swing row from the standing ankle height, 5 cm clearance": replace(SESSION8, balance=PRICE7),
    "+ the balance shift priced 0.2 per m^2 (session 8's default)": SESSION8,
    "+ arm steps of 0.3 rad, joint and root steps capped at 0.4 rad a frame (the default)": RefineConfig(),
}
STRIDES = {  # measured with session 8's settings
    "smoothed steps on every frame": replace(SESSION8, coarse_stride=1, balance=PRICE7),
    "smoothed steps on every 2nd frame": replace(SESSION8, balance=PRICE7),
    "smoothed steps on every 3rd frame": replace(SESSION8, coarse_stride=3, balance=PRICE7),
    "every 2nd frame, 4 steps, 3 balance passes": replace(SESSION8, iterations=4, balance_passes=3, balance=PRICE7),
}


def counts(outputs, th: CheckThresholds) -> dict:
    frames = selfs = air = sunk = floats = grounds = 0
    slide, steps, residual, infeasible = 0.0, 0, 0.0, 0
    passes = dict.fromkeys(("self_collision", "foot_skating", "discontinuity", "joint_torque", "all"), 0)
    for motion in outputs:
        report = check_trajectory(motion, th)
        res = {r.name: r for r in report.results}
        frames += motion.num_frames
        selfs += sum(b - a + 1 for a, b in res["self_collision"].frames)
        air += int((report.series["floor_dist"] > th.contact_band).sum())
        sunk += sum(b - a + 1 for a, b in res["ground_penetration"].frames)
        for name in ("self_collision", "foot_skating", "discontinuity", "joint_torque"):
            passes[name] += res[name].status == "pass"
        passes["all"] += report.passed
        floats += res["floating"].status == "pass"
        grounds += res["ground_penetration"].status == "pass"
        down = report.series["feet_down"]
        n = int((down[1:] & down[:-1]).sum())
        slide, steps = slide + res["foot_skating"].value * n, steps + n
        residual += float(report.series["residual_bw"].sum())
        infeasible += int((report.series["residual_bw"] > th.residual_bw).sum())
    clips = len(outputs)
    return {"frames": frames, "self_collision_frames": selfs / frames, "no_floor_contact_frames": air / frames,
            "penetration_frames": sunk / frames, "floating_pass": floats / clips,
            "ground_penetration_pass": grounds / clips, "stance_sliding_cm_s": slide / max(steps, 1),
            "residual_bw_mean": residual / frames, "infeasible_frames": infeasible / frames,
            **{f"{name}_pass": n / clips for name, n in passes.items()}}


def key_body_cm(outputs, teacher: np.ndarray, kin: G1Kinematics) -> float:
    """Mean distance (cm) of the key bodies from the teacher's (``teacher``: its key bodies, all clips'
    frames concatenated), the evaluation's measure."""
    return metrics.key_body_error(np.concatenate([key_bodies(o, kin) for o in outputs]), teacher).mean_cm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--cache", type=Path, default=None, help="cache of the teacher's outputs (MotionCache)")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    ap.add_argument("--ablation", action="store_true", help="also the refinement's changes one at a time")
    ap.add_argument("--strides", action="store_true", help="also the refinement's coarse-grid settings")
    args = ap.parse_args()
    clips, kin, th = load_clips(args.data), G1Kinematics(), CheckThresholds()
    cache = MotionCache(args.cache)
    methods = [ik_method(), checkpoint_method(args.checkpoint), checkpoint_method(args.checkpoint, refine=False)]
    table, teacher = {}, None
    for method in tqdm(methods, desc="methods"):
        if method.kind == "ik":
            outputs = [cache.get(method, c.sha256, 0.0, 0) for c in clips]
            todo = [i for i, o in enumerate(outputs) if o is None]
            for i, motion in zip(todo, retarget(method, [clips[i].motion for i in todo], kin), strict=True):
                cache.put(method, clips[i].sha256, 0.0, 0, motion)
                outputs[i] = motion
        else:
            outputs = retarget(method, [c.motion for c in clips], kin)
        if teacher is None:  # the first method is the teacher
            teacher = np.concatenate([key_bodies(o, kin) for o in outputs])
        table[method.name] = counts(outputs, th) | {"key_body_cm": key_body_cm(outputs, teacher, kin)}
    variants = (ABLATION if args.ablation else {}) | (STRIDES if args.strides else {})
    if variants:
        net = methods[1]
        for name, cfg in tqdm(variants.items(), desc="variants"):
            outputs = [r.motion for r in retarget_clips(net.model, net.card, [c.motion for c in clips], kin,
                                                        refinement=cfg)]
            table[name] = counts(outputs, th) | {"key_body_cm": key_body_cm(outputs, teacher, kin)}
    print("| method | self-collision > 1 cm (frames) | no geom within 3 cm of the floor (frames) | "
          "in the floor > 1 cm (frames) | floating pass (clips) | ground_penetration pass (clips) | "
          "stance sliding (cm/s) | mean residual (BW) | infeasible frames | key-body to teacher (cm) | "
          "clips passing self_collision / foot_skating / discontinuity / joint_torque / all |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, c in table.items():
        print(f"| {name} | {100 * c['self_collision_frames']:.1f} % | {100 * c['no_floor_contact_frames']:.1f} % | "
              f"{100 * c['penetration_frames']:.1f} % | {100 * c['floating_pass']:.0f} % | "
              f"{100 * c['ground_penetration_pass']:.0f} % | {c['stance_sliding_cm_s']:.1f} | "
              f"{c['residual_bw_mean']:.4f} | {100 * c['infeasible_frames']:.1f} % | {c['key_body_cm']:.2f} | "
              + " / ".join(f"{round(c[f'{n}_pass'] * len(clips))}" for n in
                           ("self_collision", "foot_skating", "discontinuity", "joint_torque", "all")) + " |")
    if args.out:
        args.out.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
