"""Dynamic feasibility of converted trajectories, before and after ``ikmr filter``: the filter figures of
README.md and docs/benchmarks.md (scripts/build_models.sh runs it).

usage: python scripts/dynamics_report.py NAME=DIR [NAME=DIR ...] [--filtered NAME=DIR:FROM_NAME ...]

For each folder of native NPZ files: frames whose base residual exceeds 0.05 body weights (the
``dynamic_feasibility`` measure), the mean residual, frames with every torque within its limit, mean joint
jerk. A filtered folder (``ikmr filter`` output, with its filter.jsonl) is also compared with the folder
it came from on the same clips: key-body deviation and jerk ratio, and how many clips the filter lost.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ikmr_cli import metrics
from ikmr_cli.files import read_jsonl
from ikmr_cli.io.native import read_native
from ikmr_cli.physics.checks import CheckThresholds, check_trajectory
from ikmr_cli.robot.g1 import load_spec


def measure(folder: Path, only: set[str] | None = None) -> dict:
    spec, th = load_spec(), CheckThresholds()
    res, tq_ok, jerk, names = [], [], [], []
    for f in sorted(folder.rglob("*.npz")):
        rel = str(f.relative_to(folder))
        if only is not None and rel not in only:
            continue
        motion = read_native(f)[0]
        rep = check_trajectory(motion, th)
        res.append(rep.series["residual_bw"])
        tq_ok.append((np.abs(rep.series["torque"]) <= spec.effort_limit).all(axis=1))
        jerk.append(metrics.mean_joint_jerk(motion.dof_pos, motion.fps))
        names.append(rel)
    r = np.concatenate(res)
    return {
        "clips": len(names), "frames": int(r.size),
        "infeasible_frames_pct": 100 * float((r > th.residual_bw).mean()),
        "residual_bw_mean": float(r.mean()),
        "torque_within_limits_pct": 100 * float(np.concatenate(tq_ok).mean()),
        "mean_jerk": float(np.mean(jerk)), "names": names,
    }


def main(args: list[str]) -> int:
    folders = dict(a.split("=", 1) for a in args if ":" not in a.split("=", 1)[1])
    out = {name: measure(Path(folder)) for name, folder in folders.items()}
    for a in args:
        name, rest = a.split("=", 1)
        if ":" not in rest:
            continue
        folder, parent = (Path(p) for p in rest.rsplit(":", 1))
        recs = [rec for _, rec in read_jsonl(folder / "filter.jsonl")]
        kept = {rec["file"] for rec in recs}
        frames = [rec["frames"] for rec in recs]
        m = measure(folder)
        base = measure(Path(folders[str(parent)]), kept)
        m.update({
            "lost_clips": out[str(parent)]["clips"] - len(kept),
            "deviation_cm_mean": float(np.average([rec["deviation_cm_mean"] for rec in recs], weights=frames)),
            "input_on_kept": {k: base[k] for k in ("infeasible_frames_pct", "residual_bw_mean",
                                                   "torque_within_limits_pct", "mean_jerk")},
            "filter_frames_per_s": float(sum(frames) / sum(f / rec["frames_per_s"] for f, rec in zip(frames, recs, strict=True))),
        })
        out[name] = m
    for name, m in out.items():
        m.pop("names")
        print(name, json.dumps(m))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
