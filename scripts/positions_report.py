"""Joint positions in: the figures of docs/evaluation/positions.md (dev script).

Exports the held-out clips (scripts/holdout.txt; those up to MAX_SECONDS long: AMASS layout, BVH and
ASF/AMC of CMU subjects 02, 07 and 131, the CC3 walks of 07) with the project's own forward kinematics
to SMPL-22 and Human3.6M-17 joint positions in HumanML3D's axes and rate (20 fps, y up, plain .npy),
converts them with the network (default checkpoint, refined, as ``ikmr convert``) and the IK teacher
(``--method ik``), and prints, key-body mean distances in cm, frame-weighted over the clips (worst clip
beside):

- SMPL-22 positions against the original file, per method;
- Human3.6M-17 against SMPL-22, per method;
- 2 cm iid jitter on every coordinate of the SMPL-22 positions (seed 0): distance from the clean
  result (and the clips further than 3 cm); mean joint jerk of the network beside the teacher's on the
  same file read the same way (``--method ik`` on it: the reader's jitter filter acts for both), and
  beside the teacher's on the file unfiltered (``PositionOptions(denoise=False)``); AKTE and MKJA of
  both (``metrics``; key joints ``metrics.KEY_JOINT_BODIES``);
- the jumps and hops: the robot pelvis's height range from positions over its range from the file;
- where the network's jerk comes from (``JERK_SOURCES``): unrefined, refined, the refinement without
  its last unsmoothed step, without that step's joint damping, and without its capsule rows, on the
  clean and the jittered positions;
- speed: reading the held-out AMASS npz and the SMPL-22 positions of the same motion at the model
  rate, and ``ikmr convert`` (network, 2 workers) on ``--copies`` links to each, in ``--repeats`` rounds
  of both forms one after the other (order alternating): per round the ratio of frames per second of wall
  time and of the convert's CPU time, and the median round.

    python scripts/positions_report.py [--save OUT.json] [--parts quality,sources,speed] [--copies 8] [--repeats 4]
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.quality import key_bodies
from ikmr_cli.evaluate.robustness import key_joint_positions
from ikmr_cli.evaluate.runner import checkpoint_method, ik_method, retarget
from ikmr_cli.io.position_layouts import positions_array
from ikmr_cli.io.positions import PositionOptions
from ikmr_cli.io.readers import read_motion, scan_motion_files
from ikmr_cli.model.features import MODEL_FPS
from ikmr_cli.paths import DEFAULT_CHECKPOINT
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.refine_setup import RefineConfig
from ikmr_cli.teacher.pairs import clip_id
from ikmr_cli.train.dataset import read_holdout

SHARED = Path(__file__).resolve().parents[2] / "shared" / "motions"  # ../shared beside the checkout
HOLDOUT = Path(__file__).resolve().parent / "holdout.txt"
MAX_SECONDS = 10.0
JITTER_M = 0.02
JITTER_NEAR_CM = 3.0  # the target: a jittered clip within this of its clean result
JUMPS = ("131_03", "131_04", "131_08", "02_04")  # start-hop-stop, hop, jump-stop, jump-balance


def held_out_clips() -> list[tuple[str, Path]]:
    patterns = read_holdout(str(HOLDOUT))
    return [(cid, p) for p in scan_motion_files(SHARED).files
            if any(fnmatch.fnmatchcase(cid := clip_id(p, SHARED), pat) for pat in patterns)]


def distance(a, b, kin) -> float:
    ka, kb = key_bodies(a, kin), key_bodies(b, kin)
    n = min(len(ka), len(kb))
    return metrics.key_body_error(ka[:n], kb[:n]).mean_cm


def pooled(values: list[float], frames: list[int]) -> tuple[float, float]:
    return float(np.average(values, weights=frames)), float(np.max(values))


def read_seconds(files: list[Path]) -> tuple[float, float]:
    """Seconds to read every file at the model rate: wall time, and CPU time of this process."""
    start, cpu = time.perf_counter(), time.process_time()
    for f in files:
        read_motion(f, fps=MODEL_FPS)
    return time.perf_counter() - start, time.process_time() - cpu


def convert_rate(folder: Path, out: Path) -> tuple[float, float]:
    """``ikmr convert`` (network, 2 workers, the process start included) on a folder: frames per second
    of wall time, and per second of CPU time of its processes (user + system; on a shared host less
    sensitive than the wall time to what else runs)."""
    start, cpu = time.perf_counter(), children_cpu_s()
    subprocess.run([str(Path(sys.executable).parent / "ikmr"), "convert", str(folder), str(out), "--no-progress",
                    "--workers", "2"], check=True, capture_output=True)
    seconds, cpu_seconds = time.perf_counter() - start, children_cpu_s() - cpu
    rows = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines() if line.strip()]
    frames = sum(r["frames"] for r in rows if r.get("status") == "ok")
    return frames / seconds, frames / cpu_seconds


def children_cpu_s() -> float:
    """CPU seconds (user + system) of this process's finished child processes."""
    times = os.times()
    return times.children_user + times.children_system


def speed(amass: list[Path], positions: list[Path], work: Path, copies: int, repeats: int) -> dict:
    """Reading each AMASS file and its positions file at the model rate, and ``ikmr convert`` frames/s on
    ``copies`` links to each (so that the clips, not the start, dominate): ``repeats`` rounds, the two
    forms one after the other in each (the order swapped every round). A round's ratio (positions over
    AMASS) compares two runs a few seconds apart, so the host's drift cancels; the median round's is
    reported."""
    for name, files in (("amass", amass), ("positions", positions)):
        (work / name).mkdir()
        for f in files:
            for k in range(copies):
                (work / name / f"{f.stem}_{k}{f.suffix}").symlink_to(f)
    read_motion(positions[0], fps=MODEL_FPS), read_motion(amass[0], fps=MODEL_FPS)  # imports, caches
    rounds = []
    for run in range(repeats):
        order = ("amass", "positions") if run % 2 == 0 else ("positions", "amass")
        row = {}
        for name in order:
            row[f"read_{name}_s"], row[f"read_{name}_cpu_s"] = read_seconds(amass if name == "amass" else positions)
        for name in order:
            row[name], row[f"{name}_cpu"] = convert_rate(work / name, work / f"out_{name}_{run}")
        row["read_ratio"] = row["read_amass_s"] / row["read_positions_s"]
        row["read_cpu_ratio"] = row["read_amass_cpu_s"] / row["read_positions_cpu_s"]
        row["ratio"] = row["positions"] / row["amass"]
        row["cpu_ratio"] = row["positions_cpu"] / row["amass_cpu"]
        rounds.append(row)
        print(f"  round {run + 1}: read AMASS {row['read_amass_s']:.3f} s, positions {row['read_positions_s']:.3f} s "
              f"(CPU {row['read_amass_cpu_s']:.3f}, {row['read_positions_cpu_s']:.3f}); "
              f"convert AMASS {row['amass']:.0f}, positions {row['positions']:.0f} frames/s "
              f"(ratio {row['ratio']:.2f}); per CPU second AMASS {row['amass_cpu']:.0f}, positions "
              f"{row['positions_cpu']:.0f} (ratio {row['cpu_ratio']:.2f})", flush=True)
    median = lambda k: float(np.median([r[k] for r in rounds]))  # noqa: E731
    return {"rounds": rounds, **{k: median(k) for k in rounds[0]}}


# Where the network path's jerk comes from: its output unrefined, the refinement without its last (unsmoothed)
# Gauss-Newton step, without that step's damping of the joints, and without the capsule rows that step resolves
# collisions with.
JERK_SOURCES = {"unrefined": None, "refined": RefineConfig(), "no sharp step": RefineConfig(sharp_iterations=0),
                "undamped sharp step": RefineConfig(sharp_damping=0.0),
                "no capsule rows": RefineConfig(collision=0.0)}


def jerk_sources(method, read: dict, frames: list[int], kin) -> dict:
    """The network's mean joint jerk on the clean and the jittered SMPL-22 positions per ``JERK_SOURCES``."""
    out = {}
    for name, cfg in JERK_SOURCES.items():
        out[name] = {key: pooled([metrics.mean_joint_jerk(r.motion.dof_pos, r.motion.fps) for r in
                                  retarget_clips(method.model, method.card, read[key], kin, refinement=cfg)], frames)[0]
                     for key in ("smpl22", "jitter")}
        print(f"  network jerk, {name}: clean {out[name]['smpl22']:.0f}, jittered {out[name]['jitter']:.0f} rad/s^3",
              flush=True)
    return out


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="ikmr_positions_"))
    try:
        return report(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def report(work: Path) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", type=Path)
    ap.add_argument("--parts", default="quality,sources,speed", help="quality, sources (of the network's jerk), "
                    "speed (comma-separated)")
    ap.add_argument("--copies", type=int, default=8, help="speed: links to each clip in the converted folders")
    ap.add_argument("--repeats", type=int, default=4, help="speed: rounds of both forms, alternating")
    args = ap.parse_args()
    kin = G1Kinematics()
    methods = {"network": checkpoint_method(DEFAULT_CHECKPOINT), "teacher": ik_method()}
    ids, orig, read = [], [], {k: [] for k in ("smpl22", "h36m17", "jitter", "jitter_raw")}
    amass_files, position_files = [], []
    rng = np.random.default_rng(0)
    for cid, path in held_out_clips():
        motion = read_motion(path, fps=MODEL_FPS)
        if motion.duration_s > MAX_SECONDS:
            continue
        src = read_motion(path, fps=20.0)
        ids.append(cid)
        orig.append(motion)
        for layout in ("smpl22", "h36m17"):
            np.save(work / f"{cid}_{layout}.npy", positions_array(src, layout).astype(np.float32))
            read[layout].append(read_motion(work / f"{cid}_{layout}.npy", fps=MODEL_FPS))
        arr = positions_array(src, "smpl22")
        np.save(work / f"{cid}_jitter.npy", arr + rng.normal(0.0, JITTER_M, arr.shape))
        read["jitter"].append(read_motion(work / f"{cid}_jitter.npy", fps=MODEL_FPS))
        read["jitter_raw"].append(read_motion(work / f"{cid}_jitter.npy", fps=MODEL_FPS,
                                              positions=PositionOptions(denoise=False)))
        if path.suffix == ".npz":
            amass_files.append(path)
            position_files.append(work / f"{cid}_smpl22.npy")
    frames = [m.num_frames for m in orig]
    parts = args.parts.split(",")
    print(f"{len(ids)} held-out clips up to {MAX_SECONDS:g} s ({sum(frames)} frames at {MODEL_FPS:g} fps); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs", flush=True)
    report: dict = {"clips": ids, "frames": sum(frames)}
    for name, method in methods.items() if "quality" in parts else ():
        t0 = time.perf_counter()
        out = {"orig": retarget(method, orig, kin)}
        for key in ("smpl22", "h36m17", "jitter") + (("jitter_raw",) if name == "teacher" else ()):
            out[key] = retarget(method, read[key], kin)
        d22 = [distance(a, b, kin) for a, b in zip(out["smpl22"], out["orig"], strict=True)]
        d36 = [distance(a, b, kin) for a, b in zip(out["h36m17"], out["smpl22"], strict=True)]
        dj = [distance(a, b, kin) for a, b in zip(out["jitter"], out["smpl22"], strict=True)]
        row = {"smpl22_vs_file_cm": pooled(d22, frames), "h36m_vs_smpl22_cm": pooled(d36, frames),
               "jitter_vs_clean_cm": pooled(dj, frames),
               "jitter_over_3cm": {cid: round(d, 2) for cid, d in zip(ids, dj, strict=True) if d > JITTER_NEAR_CM}}
        for key in ("smpl22", "jitter") + (("jitter_raw",) if name == "teacher" else ()):
            row[f"jerk_{key}"] = pooled([metrics.mean_joint_jerk(m.dof_pos, m.fps) for m in out[key]], frames)[0]
        for key in ("jitter",) + (("jitter_raw",) if name == "teacher" else ()):
            clean = [key_joint_positions(m, kin) for m in out["smpl22"]]
            noisy = [key_joint_positions(m, kin) for m in out[key]]
            row[f"akte_{key}_cm"] = pooled([100 * metrics.akte(c[:len(n)], n[:len(c)])
                                            for c, n in zip(clean, noisy, strict=True)], frames)[0]
            row[f"mkja_{key}"] = pooled([metrics.mkja(n, MODEL_FPS) for n in noisy], frames)[0]
        jumps = [(cid, np.ptp(p.root_pos[:, 2]) / max(np.ptp(o.root_pos[:, 2]), 1e-9))
                 for cid, p, o in zip(ids, out["smpl22"], out["orig"], strict=True) if any(j in cid for j in JUMPS)]
        row["jump_rise_ratio"] = {cid: round(float(r), 3) for cid, r in jumps}
        row["seconds"] = time.perf_counter() - t0
        report[name] = row
        print(f"{name}: SMPL-22 vs file {row['smpl22_vs_file_cm'][0]:.2f} cm (worst {row['smpl22_vs_file_cm'][1]:.2f}); "
              f"H36M-17 vs SMPL-22 {row['h36m_vs_smpl22_cm'][0]:.2f} (worst {row['h36m_vs_smpl22_cm'][1]:.2f}); "
              f"jittered vs clean {row['jitter_vs_clean_cm'][0]:.2f} (worst {row['jitter_vs_clean_cm'][1]:.2f}); "
              f"jerk clean {row['jerk_smpl22']:.0f}, jittered {row['jerk_jitter']:.0f} rad/s^3; "
              f"AKTE {row['akte_jitter_cm']:.2f} cm, MKJA {row['mkja_jitter']:.2f} m/s^2", flush=True)
        print(f"  jittered clips further than {JITTER_NEAR_CM:g} cm from clean: {len(row['jitter_over_3cm'])} of {len(ids)} "
              f"{row['jitter_over_3cm']}", flush=True)
        print(f"  jump rise (pelvis height range, positions / file): {row['jump_rise_ratio']}", flush=True)
    if "quality" in parts:
        net, teacher = report["network"], report["teacher"]
        report["jerk_ratio_same_file"] = net["jerk_jitter"] / teacher["jerk_jitter"]
        report["jerk_ratio_unfiltered_teacher"] = net["jerk_jitter"] / teacher["jerk_jitter_raw"]
        print(f"jittered jerk, network / teacher on the same file: {report['jerk_ratio_same_file']:.2f}; "
              f"/ teacher on the file unfiltered: {report['jerk_ratio_unfiltered_teacher']:.2f} (teacher unfiltered: "
              f"jerk {teacher['jerk_jitter_raw']:.0f}, AKTE {teacher['akte_jitter_raw_cm']:.2f} cm, "
              f"MKJA {teacher['mkja_jitter_raw']:.2f})", flush=True)
    if "sources" in parts:
        report["jerk_sources"] = jerk_sources(methods["network"], read, frames, kin)
    if "speed" in parts:
        report["speed"] = s = speed(amass_files, position_files, work, args.copies, args.repeats)
        print(f"reading at {MODEL_FPS:g} fps ({len(amass_files)} clips, median of {args.repeats} rounds): AMASS npz "
              f"{s['read_amass_s']:.3f} s, SMPL-22 positions {s['read_positions_s']:.3f} s (AMASS / positions "
              f"{s['read_ratio']:.2f}); CPU time AMASS {s['read_amass_cpu_s']:.3f} s, positions "
              f"{s['read_positions_cpu_s']:.3f} s (AMASS / positions {s['read_cpu_ratio']:.2f})")
        each = ", ".join(f"{r['ratio']:.2f}" for r in s["rounds"])
        each_cpu = ", ".join(f"{r['cpu_ratio']:.2f}" for r in s["rounds"])
        print(f"convert end to end ({args.copies} links to each of {len(amass_files)} clips, median round): AMASS npz "
              f"{s['amass']:.0f} frames/s, SMPL-22 positions {s['positions']:.0f} frames/s (positions / AMASS "
              f"{s['ratio']:.2f}; the rounds: {each}; load average {os.getloadavg()[0]:.1f})")
        print(f"convert per CPU second of its processes: AMASS npz {s['amass_cpu']:.0f} frames, SMPL-22 positions "
              f"{s['positions_cpu']:.0f} (positions / AMASS {s['cpu_ratio']:.2f}; the rounds: {each_cpu})")
    if args.save:
        args.save.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
