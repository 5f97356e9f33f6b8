"""The vertical-motion table of motion that leaves the ground: per clip, the scaled source, the IK teacher
and a checkpoint through the converter's default path (dev script; docs/evaluation/vertical.md).

Every figure is ``evaluate.vertical``'s, the same as ``ikmr eval``'s (definitions in its docstring):
pelvis height range (1st-99th percentile) and its ratio over the scaled source's (the height its standing
legs give; over its floor line beside it),
flight frames (no sole within 2 cm), the ballistic residual |a_z + g| / g of the centre of mass over the
flight frames, the pelvis height error's 95th percentile and the key bodies' mean distance to the
teacher's (world and pelvis frame).

    python scripts/vertical_report.py [--checkpoint models/ikmr_g1.safetensors] [--cache DIR]
        [--save OUT.json] [--before BEFORE.json] [--outputs DIR]

``--outputs DIR`` measures native files DIR/<clip id>.npz (another version's outputs) as the default
column instead of converting; ``--before`` prints a saved table's default column beside this run's.
Clips are read from ../shared/motions beside the checkout (held-out subjects 02, 07, 131; the runs, the hop and the leap
marked "trained"). ``--strip ID FIRST LAST OUT.png`` also renders six frames from FIRST to LAST of that
clip's default output, the source's skeleton over the robot (docs/run_strip.png, docs/jump_strip.png)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from ikmr_cli.evaluate.runner import MotionCache, checkpoint_method, ik_method, load_clips, retarget
from ikmr_cli.evaluate.vertical import key_body_distances, source_measures, source_track, vertical_measures
from ikmr_cli.io.native import read_native
from ikmr_cli.paths import DEFAULT_CHECKPOINT
from ikmr_cli.physics.checks import check_trajectory
from ikmr_cli.physics.render import render_frames
from ikmr_cli.robot.fk import G1Kinematics

SHARED = Path(__file__).resolve().parents[2] / "shared" / "motions"  # ../shared beside the checkout
CLIPS = {  # clip id -> (kind, held out)
    "amass_like__cmu_131_03_start_hop_stop_mj_poses": ("hop", True),
    "cmu_bvh__cmu_131_03_start_hop_stop_mj": ("hop", True),
    "amass_like__cmu_131_04_poses": ("hop", True),
    "amass_like__cmu_131_08_poses": ("jump", True),
    "amass_like__cmu_02_04_poses": ("jump", True),
    "amass_like__cmu_02_01_walk_poses": ("walk", True),
    "amass_like__cmu_07_03_poses": ("walk", True),
    "amass_like__cmu_07_05_poses": ("walk", True),
    "amass_like__cmu_02_02_poses": ("walk", True),
    "amass_like__cmu_131_11_poses": ("walk", True),
    "amass_like__cmu_131_13_poses": ("walk", True),
    **{f"cmu_cc3_bvh__007_{i:02d}": ("walk", True) for i in (1, 2, 4, 6, 7, 8, 9, 10, 11, 12)},
    "amass_like__cmu_09_06_poses": ("run", False),
    "amass_like__amp_humanoid_run_poses": ("run", False),
    "amass_like__amp_humanoid_hop_poses": ("hop", False),
    "amass_like__cmu_05_06_dance_cartwheel_pirouette_jete_poses": ("leap", False),
}


def measure(clips, outs: dict, kin: G1Kinematics) -> dict:
    """Per clip: the source's figures and each method's (``outs``: name -> outputs; "teacher" first)."""
    table = {}
    for i, clip in enumerate(clips):
        src = source_track(clip.motion)
        row = {"kind": CLIPS[clip.id][0], "held_out": CLIPS[clip.id][1], "frames": clip.motion.num_frames,
               "source": source_measures(src, clip.motion.fps)}
        teacher = outs["teacher"][i]
        for name, out in ((n, o[i]) for n, o in outs.items()):
            series = check_trajectory(out).series
            other = None if name == "teacher" else teacher
            row[name] = vertical_measures(out, series, src, other)
            if other is not None:
                row[name] |= key_body_distances(out, teacher, kin)
        table[clip.id] = row
    return table


def _num(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _fmt(d: dict) -> str:
    s = (f"{d['pelvis_range_m']:.3f} ({_num(d['pelvis_range_ratio'], '.2f')}x;"
         f" {_num(d.get('floor_range_ratio'), '.2f')}x over the floor line) / {d['flight_frames']}"
         f" / {_num(d['ballistic_residual_g'], '.2f')}")
    if "key_body_world_cm" in d:
        s += (f" / {d['pelvis_height_err_p95_cm']:.1f} / {d['key_body_pelvis_cm']:.1f}"
              f" / {d['key_body_world_cm']:.1f}")
    return s


def print_table(table: dict, before: dict | None) -> None:
    cols = "clip | kind | source range / flight / residual g | teacher range (ratio) / flight / residual g"
    cols += " | default range (ratio) / flight / residual g / height err p95 cm / keys pelvis / world cm"
    cols += " | before: the same" if before else ""
    print(cols)
    for cid, row in table.items():
        src = row["source"]
        name = cid.replace("__", "/").replace("_poses", "") + ("" if row["held_out"] else " (trained on)")
        line = (f"{name} | {row['kind']} | {src['pelvis_range_m']:.3f} / {src['flight_frames']}"
                f" / {_num(src['ballistic_residual_g'], '.2f')} | {_fmt(row['teacher'])} | {_fmt(row['default'])}")
        if before and cid in before:
            line += f" | {_fmt(before[cid]['default'])}"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    ap.add_argument("--cache", type=Path, default=None, help="keep the teacher's outputs here")
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--before", type=Path, default=None, help="a saved table whose default column to print too")
    ap.add_argument("--outputs", type=Path, default=None, help="measure DIR/<clip id>.npz as the default column")
    ap.add_argument("--clips", nargs="*", default=None, help="clip ids (default: all of the table)")
    ap.add_argument("--strip", nargs=4, action="append", default=[], metavar=("ID", "FIRST", "LAST", "OUT"))
    args = ap.parse_args()
    ids = tuple(args.clips or CLIPS)
    clips = sorted(load_clips(SHARED, ids), key=lambda c: ids.index(c.id))
    kin = G1Kinematics()
    cache, ik = MotionCache(args.cache), ik_method()
    teacher = []
    for c in clips:
        out = cache.get(ik, c.sha256, 0.0, 0)
        if out is None:
            out = retarget(ik, [c.motion], kin)[0]
            cache.put(ik, c.sha256, 0.0, 0, out)
        teacher.append(out)
    if args.outputs:
        default = [read_native(args.outputs / f"{c.id}.npz")[0] for c in clips]
    else:
        default = retarget(checkpoint_method(args.checkpoint), [c.motion for c in clips], kin)
    table = measure(clips, {"teacher": teacher, "default": default}, kin)
    before = json.loads(args.before.read_text()) if args.before else None
    print_table(table, before)
    if args.save:
        args.save.write_text(json.dumps(table, indent=1))
    for cid, first, last, out in args.strip:
        i = [c.id for c in clips].index(cid)
        frames = np.linspace(int(first), int(last), 6).round().astype(int)
        images = render_frames(default[i], frames, human=clips[i].motion)
        iio.imwrite(out, np.concatenate(list(images), axis=1))
        print(f"wrote {out} (frames {', '.join(map(str, frames))})")


if __name__ == "__main__":
    main()
