"""The vertical-motion table of motion that leaves the ground: per clip, the scaled source, the IK teacher
and a checkpoint through the converter's default path (dev script).

Per clip and method:
- pelvis height range (m): max - min of the pelvis height, and the method's range over the scaled
  source's: the human pelvis's range above the source's floor line (``teacher.scaling.source_floor``:
  mocap floors drift by a few cm over a clip) times the teacher's leg ratio; the raw range is beside it;
- flight frames: no foot collision geom within 2 cm of the floor (MuJoCo kinematics); the source's are
  its flights as the converter finds them (``teacher.contact.source_vertical``);
- the flight residual: mean |a_z + g| (m/s^2) of the centre of mass over the method's own flight frames
  (the scaled source: its pelvis);
- key bodies: mean distance (cm) to the teacher's, in the pelvis frame and in the world.

    python scripts/vertical_report.py [--checkpoint models/ikmr_g1.safetensors] [--cache DIR]
        [--save OUT.json] [--before BEFORE.json]

``--before`` prints the saved table's default column beside this run's. Clips are read from
/work/shared/motions (held-out subjects 02, 07, 131; the runs, the hop and the leap marked "trained").
``--strip ID FIRST LAST OUT.png`` also renders six frames from FIRST to LAST of that clip's default
output, the source's skeleton over the robot (docs/run_strip.png, docs/jump_strip.png)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np

from ikmr_cli import metrics
from ikmr_cli.evaluate.quality import key_bodies
from ikmr_cli.evaluate.runner import MotionCache, checkpoint_method, ik_method, load_clips, retarget
from ikmr_cli.human import canonical
from ikmr_cli.model.features import root_scale
from ikmr_cli.paths import DEFAULT_CHECKPOINT
from ikmr_cli.physics.render import render_frames
from ikmr_cli.robot import g1
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.post import body_poses
from ikmr_cli.teacher.contact import source_vertical
from ikmr_cli.teacher.scaling import KEY_JOINTS, source_floor

SHARED = Path("/work/shared/motions")
CLIPS = {  # clip id -> (kind, held out)
    "amass_like__cmu_131_03_start_hop_stop_mj_poses": ("hop", True),
    "cmu_bvh__cmu_131_03_start_hop_stop_mj": ("hop", True),
    "amass_like__cmu_131_04_poses": ("hop", True),
    "amass_like__cmu_131_08_poses": ("jump", True),
    "amass_like__cmu_02_04_poses": ("jump", True),
    "amass_like__cmu_02_01_walk_poses": ("walk", True),
    "amass_like__cmu_07_03_poses": ("walk", True),
    "amass_like__cmu_09_06_poses": ("run", False),
    "amass_like__amp_humanoid_run_poses": ("run", False),
    "amass_like__amp_humanoid_hop_poses": ("hop", False),
    "amass_like__cmu_05_06_dance_cartwheel_pirouette_jete_poses": ("leap", False),
}
FLIGHT_GAP_M = 0.02
G = 9.81


def _foot_geoms(model: mujoco.MjModel) -> np.ndarray:
    feet = {model.body(b).id for b in g1.FOOT_BODIES.values()}
    return np.array([i for i in range(model.ngeom) if model.geom_bodyid[i] in feet
                     and (model.geom_contype[i] or model.geom_conaffinity[i])])


def _geom_bottom(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    """Lowest height of the geoms (capsules and spheres exactly, anything else by its bounding radius)."""
    low = np.inf
    for i in geoms:
        z, size, kind = data.geom_xpos[i, 2], model.geom_size[i], model.geom_type[i]
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            low = min(low, z - abs(data.geom_xmat[i].reshape(3, 3)[2, 2]) * size[1] - size[0])
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = min(low, z - size[0])
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            low = min(low, z - np.abs(data.geom_xmat[i].reshape(3, 3)[2]) @ size)
        else:
            low = min(low, z - model.geom_rbound[i])
    return float(low)


def kinematics(motion, model: mujoco.MjModel, spec) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: lowest foot geom height (T,) and centre-of-mass height (T,), by MuJoCo kinematics."""
    from ikmr_cli.physics.sweep import motion_qpos

    data = mujoco.MjData(model)
    geoms = _foot_geoms(model)
    qpos = motion_qpos(model, spec, motion)
    low, com = np.empty(len(qpos)), np.empty(len(qpos))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        low[t], com[t] = _geom_bottom(model, data, geoms), data.subtree_com[0, 2]
    return low, com


def ballistic_residual(z: np.ndarray, flight: np.ndarray, fps: float) -> float:
    """Mean |z'' + g| (m/s^2) over the flight frames that have both neighbours (nan: none)."""
    acc = np.full(len(z), np.nan)
    acc[1:-1] = (z[2:] - 2 * z[1:-1] + z[:-2]) * fps ** 2
    sel = flight & np.isfinite(acc)
    return float(np.abs(acc[sel] + G).mean()) if sel.any() else float("nan")


def pelvis_frame_keys(motion, kin: G1Kinematics) -> np.ndarray:
    pos, quat = body_poses(motion, kin)
    from scipy.spatial.transform import Rotation

    inv = Rotation.from_quat(quat[:, 0], scalar_first=True).inv()
    keys = key_bodies(motion, kin) - pos[:, :1]
    return np.stack([inv.apply(keys[:, k]) for k in range(keys.shape[1])], axis=1)


def measure(clips, outs: dict, kin: G1Kinematics) -> dict:
    model = g1.load_mj_model(scene=False)
    table = {}
    for i, clip in enumerate(clips):
        m = clip.motion
        pos = canonical.joint_positions(m)
        scale = root_scale(canonical.canonical_offsets(m.offsets))
        src_z = (m.root_pos[:, 2] - source_floor(pos[:, KEY_JOINTS], m.fps)) * scale
        src_flight = source_vertical(pos, m.fps, canonical.leg_length(m.offsets))[0]
        row = {"kind": CLIPS[clip.id][0], "held_out": CLIPS[clip.id][1], "frames": m.num_frames,
               "source": {"range_m": float(np.ptp(src_z)), "raw_range_m": float(np.ptp(m.root_pos[:, 2] * scale)),
                          "flight": int(src_flight.sum()),
                          "residual": ballistic_residual(src_z, src_flight, m.fps)}}
        teacher = outs["teacher"][i]
        t_keys, t_world = pelvis_frame_keys(teacher, kin), key_bodies(teacher, kin)
        for name, out in ((n, o[i]) for n, o in outs.items()):
            low, com = kinematics(out, model, kin.spec)
            flight = low > FLIGHT_GAP_M
            row[name] = {"range_m": float(np.ptp(out.root_pos[:, 2])),
                         "ratio": float(np.ptp(out.root_pos[:, 2]) / max(np.ptp(src_z), 1e-9)),
                         "flight": int(flight.sum()), "residual": ballistic_residual(com, flight, out.fps),
                         "below_cm": float(100 * max(0.0, -low.min()))}
            if name != "teacher":
                row[name]["keys_pelvis_cm"] = metrics.key_body_error(pelvis_frame_keys(out, kin), t_keys).mean_cm
                row[name]["keys_world_cm"] = metrics.key_body_error(key_bodies(out, kin), t_world).mean_cm
        table[clip.id] = row
    return table


def _fmt(d: dict, keys: bool) -> str:
    s = f"{d['range_m']:.3f} ({d.get('ratio', 1.0):.2f}x) | {d['flight']} | {d['residual']:.2f}"
    return s + (f" | {d['keys_pelvis_cm']:.1f} / {d['keys_world_cm']:.1f}" if keys else "")


def print_table(table: dict, before: dict | None) -> None:
    cols = "clip | kind | source range (raw) / flight / residual | teacher range / flight / residual"
    cols += " | default range / flight / residual / keys pelvis / world cm"
    cols += " | before: range / flight / residual / keys" if before else ""
    print(cols)
    for cid, row in table.items():
        src = row["source"]
        name = cid.split("__", 1)[1].replace("_poses", "") + ("" if row["held_out"] else " (trained)")
        line = (f"{name} | {row['kind']} | {src['range_m']:.3f} ({src['raw_range_m']:.3f}) / {src['flight']}"
                f" / {src['residual']:.2f}"
                f" | {_fmt(row['teacher'], False)} | {_fmt(row['default'], True)}")
        if before and cid in before:
            line += f" | {_fmt(before[cid]['default'], True)}"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    ap.add_argument("--cache", type=Path, default=None, help="keep the teacher's outputs here")
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--before", type=Path, default=None)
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
