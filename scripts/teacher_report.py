"""Makes docs/teacher.md's per-clip table and docs/teacher_left_right.png: the IK teacher on every clip
of a folder, its quality, throughput and the left/right plot.

    python scripts/teacher_report.py ../shared/motions/amass_like --plot docs/teacher_left_right.png

Per clip (30 fps): frames outside joint limits, peak joint speed over its limit, key-body error against
the scaled human keypoints (mean / p95 cm, after removing the per-clip ground shift, a constant z),
worst foot penetration (cm), foot skating in contact (cm/s) of the robot's and the scaled source's
ankles (contact: the ankle within 3 cm of its lowest height in the clip, slow vertically),
frames with an arm inside the torso/pelvis/thighs. Then frames/s single process and with N workers.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib
import mujoco
import numpy as np

from ikmr_cli import metrics
from ikmr_cli.io.readers import read_motion, scan_motion_files
from ikmr_cli.parallel import ClipFailure, map_clips
from ikmr_cli.robot.g1 import ARM_GEOMS, BODY_GEOMS
from ikmr_cli.robot.post import body_poses, sole_heights
from ikmr_cli.teacher.ik import ik_kinematics, ik_solver, ik_targets, retarget_ik
from ikmr_cli.teacher.scaling import KEY_LINKS, KEY_NAMES

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FPS = 30.0


def load(path: Path):
    return read_motion(path, fps=FPS)


def convert(path: Path) -> int:
    return retarget_ik(load(path)).num_frames


def arm_collisions(robot) -> int:
    model = ik_solver().model
    data = mujoco.MjData(model)
    pairs = [(model.geom(a).id, model.geom(b).id) for s in ARM_GEOMS for a in ARM_GEOMS[s] for b in BODY_GEOMS]
    hits = 0
    fromto = np.zeros(6)
    for t in range(robot.num_frames):
        data.qpos[:] = np.concatenate([robot.root_pos[t], robot.root_quat[t], robot.dof_pos[t]])
        mujoco.mj_kinematics(model, data)
        hits += any(mujoco.mj_geomDistance(model, data, a, b, 0.05, fromto) < 0 for a, b in pairs)
    return hits


def skating(ankles: np.ndarray) -> float:
    """Skating (cm/s) of ankle tracks (T, 2, 3), contact = ankle height above its clip minimum (the
    same detector for the robot and the scaled source)."""
    height = ankles[..., 2] - ankles[..., 2].min(axis=0)
    return metrics.foot_skating(ankles, metrics.foot_contact(height, FPS), FPS)


def clip_row(path: Path) -> tuple[dict, float, tuple]:
    motion = load(path)
    start = time.perf_counter()
    robot = retarget_ik(motion)
    seconds = time.perf_counter() - start
    spec = ik_solver().spec
    target, _ = ik_targets(motion, ik_solver())
    kin = ik_kinematics()
    pos, _ = body_poses(robot, kin)
    key = pos[:, [kin.body_index(b) for b in KEY_LINKS]]
    target = target + np.array([0.0, 0.0, np.median(key[:, 0, 2] - target[:, 0, 2])])
    err = metrics.key_body_error(key, target)
    lim = metrics.joint_limit_violations(robot.dof_pos, spec.lower, spec.upper)
    speed = np.abs(np.diff(robot.dof_pos, axis=0)) * FPS / spec.vel_limit if robot.num_frames > 1 else np.zeros(1)
    pen = metrics.ground_penetration(sole_heights(robot, kin))
    ankles = [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")]
    robot_skate, src_skate = (skating(p[:, ankles]) for p in (key, target))
    row = {
        "clip": path.stem.removesuffix("_poses"),
        "frames": robot.num_frames,
        "limit_frames": int(round(lim.frame_fraction * robot.num_frames)),
        "speed/limit": float(speed.max()),
        "err_mean": err.mean_cm,
        "err_p95": err.p95_cm,
        "pen_cm": pen.worst_depth_cm,
        "skate": robot_skate,
        "src_skate": src_skate,
        "arm_hits": arm_collisions(robot),
    }
    return row, seconds, (motion, robot, key, target)


def plot_left_right(motion, key, target, out: Path) -> None:
    """Lateral offset from the pelvis (along the human pelvis' left axis) of hands and feet."""
    from ikmr_cli.human.fk import human_fk

    _, grot = human_fk(np.asarray(motion.quats, dtype=np.float64), np.asarray(motion.root_pos), motion.offsets)
    left = grot[:, 0, :, 0]  # the SMPL pelvis +x axis is the body's left
    left[:, 2] = 0.0
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    t = np.arange(motion.num_frames) / FPS
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, part in zip(axes, ("wrist", "ankle"), strict=True):
        for side, color in (("left", "tab:blue"), ("right", "tab:red")):
            k = KEY_NAMES.index(f"{side}_{part}")
            lat = lambda p, k=k: np.einsum("ti,ti->t", p[:, k] - p[:, 0], left)  # noqa: E731
            ax.plot(t, lat(target) * 100, color=color, lw=3, alpha=0.35, label=f"human {side} (scaled)")
            ax.plot(t, lat(key) * 100, color=color, lw=1.2, label=f"G1 {side}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{part}: cm to the body's left")
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel(f"time (s): {Path(motion.source).name}")
    fig.suptitle("Left/right check: G1 (IK teacher) vs the scaled human, pelvis-heading lateral axis")
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    tmp.replace(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("src", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--plot-clip", default="cmu_02_01_walk")
    args = ap.parse_args()
    files = scan_motion_files(args.src).files
    rows, frames, seconds = [], 0, 0.0
    print("| clip | frames | frames outside limits | peak speed / limit | key-body err mean cm | p95 cm "
          "| foot pen. cm | skating cm/s | source skating cm/s | arm-in-body frames |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for path in files:
        row, sec, extra = clip_row(path)
        rows.append(row)
        frames += row["frames"]
        seconds += sec
        print(f"| {row['clip']} | {row['frames']} | {row['limit_frames']} | {row['speed/limit']:.2f} | "
              f"{row['err_mean']:.2f} | {row['err_p95']:.2f} | {row['pen_cm']:.2f} | {row['skate']:.1f} | "
              f"{row['src_skate']:.1f} | {row['arm_hits']} |", flush=True)
        if args.plot is not None and row["clip"] == args.plot_clip:
            plot_left_right(extra[0], extra[2], extra[3], args.plot)
    err = np.array([r["err_mean"] for r in rows])
    print(f"\nall {len(rows)} clips: {frames} frames; limit frames {sum(r['limit_frames'] for r in rows)}; "
          f"key-body err mean {err.mean():.2f} cm (worst clip {err.max():.2f}); worst p95 "
          f"{max(r['err_p95'] for r in rows):.2f} cm; worst penetration {max(r['pen_cm'] for r in rows):.2f} cm; "
          f"clips skating more than source: {sum(r['skate'] > r['src_skate'] for r in rows)}; "
          f"arm-in-body frames {sum(r['arm_hits'] for r in rows)}")
    print(f"IK only, single process: {metrics.throughput(frames, seconds):.0f} frames/s")
    for workers in (1, args.workers):
        start = time.perf_counter()
        done = sum(r for _, r in map_clips(convert, files, workers, desc=f"{workers} workers")
                   if not isinstance(r, ClipFailure))
        wall = time.perf_counter() - start
        print(f"end to end (read, resample, IK), {workers} worker(s): {metrics.throughput(done, wall):.0f} frames/s "
              f"({done} frames, {wall:.1f} s)")


if __name__ == "__main__":
    main()
