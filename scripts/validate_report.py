"""Makes docs/validate.md's table of the IK teacher's outputs: the feasibility checks over every clip of a
folder, retargeted by the teacher.

    python scripts/validate_report.py ../shared/motions/amass_like --out /tmp/ikmr_teacher --fps 30

Each clip is resampled to ``--fps`` (the model rate, as ``ikmr pairs`` does), retargeted with
``retarget_ik``, written as a native trajectory under ``--out`` and checked with the default thresholds.
The table (markdown) goes to stdout, with the checker's own frames/s (check time only, no IK); every
report goes to ``OUT/reports.jsonl``.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from ikmr_cli import __version__, metrics
from ikmr_cli.io.native import write_native
from ikmr_cli.io.readers import read_motion, scan_motion_files
from ikmr_cli.physics.checks import FAIL, CheckReport, check_trajectory
from ikmr_cli.teacher import retarget_ik


def _worst_detail(report: CheckReport, name: str) -> str:
    r = report.result(name)
    if not r.details:
        return f"{r.value:.3g}"
    key, d = max(r.details.items(), key=lambda kv: kv[1]["worst"])
    return f"{d['worst']:.3g} ({key.replace('_joint', '').replace('_link', '')})"


def _row(name: str, report: CheckReport) -> str:
    failing = ", ".join(r.name for r in report.results if r.status == FAIL) or "-"
    cells = [
        name,
        str(report.num_frames),
        "pass" if report.passed else "FAIL",
        failing,
        _worst_detail(report, "joint_torque"),
        f"{report.result('self_collision').value * 100:.1f}",
        f"{report.result('ground_penetration').value * 100:.2f}",
        f"{report.result('floating').value:.2f}",
        f"{report.result('foot_skating').value:.1f}",
    ]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("src", type=Path)
    parser.add_argument("--out", type=Path, default=Path("/tmp/ikmr_teacher"))
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()
    header = ("clip", "frames", "status", "failing checks", "worst torque / limit", "self-coll. cm",
              "ground pen. cm", "longest flight s", "skating cm/s")  # fmt: skip
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    frames, check_s, fails = 0, 0.0, Counter()
    args.out.mkdir(parents=True, exist_ok=True)
    jsonl = (args.out / "reports.jsonl").open("w")
    for path in scan_motion_files(args.src).files:
        human = read_motion(path, fps=args.fps)
        robot = retarget_ik(human)
        provenance = {
            "source": str(path),
            "ikmr_version": __version__,
            "checkpoint_sha256": "",
            "method": "ik",
        }
        write_native(args.out / f"{path.stem}.npz", robot, provenance=provenance)
        report = check_trajectory(robot)
        frames += report.num_frames
        check_s += report.seconds
        fails.update(r.name for r in report.results if r.status == FAIL)
        print(_row(path.stem, report), flush=True)
        jsonl.write(json.dumps(report.to_dict()) + "\n")
    print(
        f"\nchecker: {frames} frames in {check_s:.1f} s = {metrics.throughput(frames, check_s):.0f} frames/s"
    )
    print("failing checks (clips): " + ", ".join(f"{k} {v}" for k, v in fails.most_common()))


if __name__ == "__main__":
    main()
