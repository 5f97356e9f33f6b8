"""The shared clips on other rigs (Reallusion CC3, Blender-style ReActIdle), the same CMU motion in three
encodings, and a CMU clip rewritten with every bone along its joint's local x axis."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, HumanMotion
from ikmr_cli.human.skeleton import leg_length
from ikmr_cli.io.bvh import parse_bvh, read_bvh
from ikmr_cli.io.naming import is_end_site
from ikmr_cli.io.readers import read_motion, root_travel
from ikmr_cli.io.source_motion import SourceMotion, source_positions

FEET = [SMPL_JOINTS.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
HEAD = SMPL_JOINTS.index("head")


def _positions(motion: HumanMotion) -> np.ndarray:
    return human_fk(motion.quats, motion.root_pos, motion.offsets)[0]


def _figures(motion: HumanMotion) -> dict[str, float]:
    """Standing figures of a clip: pelvis and head height above its floor (the feet's lowest twentieth),
    the floor itself, and how well the pelvis faces where the feet point (cosine, horizontal)."""
    pos = _positions(motion)
    floor = float(np.quantile(pos[:, FEET, 2].min(axis=1), 0.05))
    facing = Rotation.from_quat(motion.quats[:, 0], scalar_first=True).apply([0.0, 0.0, 1.0])[:, :2]
    feet = sum(pos[:, SMPL_JOINTS.index(f"{s}_foot"), :2] - pos[:, SMPL_JOINTS.index(f"{s}_ankle"), :2]
               for s in ("left", "right"))
    cos = np.sum(facing * feet, -1) / np.linalg.norm(facing, axis=-1) / np.linalg.norm(feet, axis=-1)
    return {"pelvis": float(np.median(motion.root_pos[:, 2])) - floor, "floor": floor,
            "head": float(np.median(pos[:, HEAD, 2])) - floor, "feet_facing": float(np.median(cos))}


CC3_WALKS = ["007_01", "007_02", "007_04", "007_06", "007_07", "007_08", "007_09", "007_10", "007_11", "007_12"]


def test_cc3_walks_travel(motions_dir: Path) -> None:
    """The CMU subject-07 walks on the CC3 rig move several metres, facing where they walk."""
    travel = {}
    for name in CC3_WALKS:
        motion = read_bvh(motions_dir / "cmu_cc3_bvh" / f"{name}.bvh")
        assert motion.format == "bvh:reallusion-cc3" and motion.joints_present == SMPL_JOINTS
        travel[name] = round(root_travel(motion), 2)
        step = np.diff(motion.root_pos[:, :2], axis=0)
        facing = Rotation.from_quat(motion.quats[1:, 0], scalar_first=True).apply([0.0, 0.0, 1.0])[:, :2]
        cos = np.sum(step * facing, -1) / np.linalg.norm(step, axis=-1) / np.linalg.norm(facing, axis=-1)
        assert travel[name] > 2.5 and np.median(cos) > 0.9, (name, travel[name], np.median(cos))
    print("CC3 walks, root travel (m):", travel)


@pytest.mark.parametrize("clip", ["cmu_cc3_bvh/007_01", "cmu_cc3_bvh/005_01", "cmu_cc3_bvh/005_12",
                                  "cmu_cc3_bvh/005_20", "reactidle_bvh/000_genuine", "reactidle_bvh/012_genuine"])
def test_cc3_and_blender_rigs_stand_like_a_person(motions_dir: Path, clip: str) -> None:
    """z-up, the pelvis 0.7-1.2 m above the feet, the head above it, the feet near height 0 (the rigs'
    pelvis joints sit at or below their hip joints, so SMPL's feet end up to ~10 cm below the file's
    floor) and the pelvis facing where the feet point."""
    motion = read_bvh(motions_dir / f"{clip}.bvh")
    assert motion.format in ("bvh:reallusion-cc3", "bvh:blender")
    figures = _figures(motion)
    print(clip, {k: round(v, 3) for k, v in figures.items()})
    assert 0.7 < figures["pelvis"] < 1.2 and 0.45 < figures["head"] - figures["pelvis"] < 0.7, figures
    assert abs(figures["floor"]) < 0.12 and figures["feet_facing"] > 0.8, figures


def test_reactidle_wrists_and_toes_are_the_bone_tips(motions_dir: Path) -> None:
    """The Blender rig has no hand or toe bones: its forearms' and feet's End Sites are SMPL's wrists and
    toes, so SMPL's forearms and feet point where the source bones do (compared along the up axis: the
    file's y is the world's z)."""
    path = motions_dir / "reactidle_bvh" / "003_genuine.bvh"
    motion, src = read_bvh(path), parse_bvh(path)
    assert motion.format == "bvh:blender" and motion.joints_present == tuple(
        j for j in SMPL_JOINTS if j != "spine3")  # spine, spine.001: SMPL's spine3 turns with spine2
    pos, source = _positions(motion), source_positions(src)
    for side, s in (("left", "L"), ("right", "R")):
        for bone, (a, b) in {("elbow", "wrist"): (f"forearm.{s}", f"forearm.{s}/end"),
                             ("ankle", "foot"): (f"foot.{s}", f"foot.{s}/end")}.items():
            smpl = pos[:, SMPL_JOINTS.index(f"{side}_{bone[1]}")] - pos[:, SMPL_JOINTS.index(f"{side}_{bone[0]}")]
            tip = source[:, src.names.index(b)] - source[:, src.names.index(a)]
            np.testing.assert_allclose(smpl[:, 2] / np.linalg.norm(smpl, axis=-1),
                                       tip[:, 1] / np.linalg.norm(tip, axis=-1), atol=1e-6)


def _normalised(motion: HumanMotion) -> np.ndarray:
    """Joint positions in leg lengths, the floor (the feet's lowest twentieth) at 0 and the first frame's
    pelvis above the origin."""
    pos = _positions(motion) / leg_length(motion.offsets)
    pos[..., 2] -= np.quantile(pos[:, FEET, 2].min(axis=1), 0.05)
    pos[..., :2] -= pos[0, 0, :2]
    return pos


@pytest.mark.parametrize(("encoded", "npz"), [
    ("cmu_bvh/cmu_02_01_walk.bvh", "cmu_02_01_walk_poses.npz"),
    ("cmu_asf_amc/02/02_02.amc", "cmu_02_02_poses.npz"),
    ("cmu_asf_amc/07/07_05.amc", "cmu_07_05_poses.npz"),
    ("cmu_bvh/cmu_05_06_dance_cartwheel_pirouette_jete.bvh", "cmu_05_06_dance_cartwheel_pirouette_jete_poses.npz"),
])
def test_the_same_motion_in_three_encodings(motions_dir: Path, encoded: str, npz: str) -> None:
    """A CMU BVH or ASF/AMC clip and its AMASS-layout version put the joints in the same places (in leg
    lengths, on one floor and start; measured: mean 0.013-0.018, worst frame and joint 0.029-0.045).
    The shared set holds no clip in both BVH and ASF/AMC (02_01 is BVH only), so the AMASS-layout file
    is the common reference."""
    got, ref = _normalised(read_motion(motions_dir / encoded)), _normalised(read_motion(motions_dir / "amass_like" / npz))
    assert got.shape == ref.shape
    dist = np.linalg.norm(got - ref, axis=-1)
    print(f"{encoded}: mean {dist.mean():.4f}, worst {dist.max():.4f} leg lengths")
    assert dist.mean() < 0.025 and dist.mean(axis=0).max() < 0.04 and dist.max() < 0.07


def _write_bvh(path: Path, src: SourceMotion, turn: np.ndarray) -> Path:
    """``src`` as a BVH whose joint k has its rest frame turned by ``turn[k]``: offsets R_p^T o, local
    rotations R_p^T L R_k (root L R_0), so that every frame puts every joint where ``src`` does."""
    parents, joints = src.parents, [k for k, n in enumerate(src.names) if not is_end_site(n)]
    glob = src.global_rot
    local = glob.copy()
    local[:, 1:] = np.swapaxes(glob[:, parents[1:]], -1, -2) @ glob[:, 1:]
    local[:, 0] = local[:, 0] @ turn[0]
    local[:, 1:] = np.swapaxes(turn[parents[1:]], -1, -2)[None] @ local[:, 1:] @ turn[1:][None]
    offsets = src.offsets.copy()
    offsets[1:] = np.einsum("kji,kj->ki", turn[parents[1:]], src.offsets[1:])
    lines = ["HIERARCHY"]

    def emit(k: int, depth: int) -> None:
        pad = "  " * depth
        site = is_end_site(src.names[k])
        lines.extend([f"{pad}{'End Site' if site else ('ROOT ' if k == 0 else 'JOINT ') + src.names[k]}", f"{pad}{{",
                      f"{pad}  OFFSET {' '.join(f'{v:.8f}' for v in offsets[k])}"])
        if not site:
            pos = "Xposition Yposition Zposition " if k == 0 else ""
            lines.append(f"{pad}  CHANNELS {6 if k == 0 else 3} {pos}Zrotation Yrotation Xrotation")
        for c in np.flatnonzero(parents == k):
            emit(int(c), depth + 1)
        lines.append(f"{pad}}}")

    emit(0, 0)
    euler = Rotation.from_matrix(local[:, joints].reshape(-1, 3, 3)).as_euler("ZYX", degrees=True)
    rows = np.concatenate([src.root_pos, euler.reshape(len(src.root_pos), -1)], axis=1)
    lines += ["MOTION", f"Frames: {len(rows)}", f"Frame Time: {1.0 / src.fps:.8f}"]
    lines += [" ".join(f"{v:.8f}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _along_x(src: SourceMotion, seed: int = 0) -> np.ndarray:
    """Per joint, a rest frame whose x axis runs along the joint's first bone of any length (a random
    twist about it); a random frame for a joint without one."""
    rng = np.random.default_rng(seed)
    turn = Rotation.random(len(src.names), random_state=seed).as_matrix()
    for k in range(len(src.names)):
        bones = [src.offsets[c] for c in np.flatnonzero(src.parents == k) if np.linalg.norm(src.offsets[c]) > 1e-6]
        if bones:
            along = Rotation.align_vectors(bones[0][None], [[1.0, 0.0, 0.0]])[0]
            turn[k] = (along * Rotation.from_euler("x", rng.uniform(-180, 180), degrees=True)).as_matrix()
    return turn


def test_bones_along_local_x_give_the_same_positions(motions_dir: Path, tmp_path: Path) -> None:
    """A rig's local axes do not change the motion read: the CMU walk rewritten with each joint's rest
    frame turned so that its bone runs along local x (its rest pose then lies along x, not standing)
    reads, against the clip itself, to the original's joint positions when that is read against the
    clip too (within 1e-3 of the leg length), and within 1.5 cm on average (3.5 cm at worst, the head
    and neck: their intermediate CMU neck link bends) of the original read against its T-pose."""
    original = motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh"
    src = parse_bvh(original)
    rotated = read_bvh(_write_bvh(tmp_path / "along_x.bvh", src, _along_x(src)))
    (tmp_path / "motion.json").write_text(json.dumps({"reference_pose": "motion"}))
    same_reference = read_bvh(original, joint_map=tmp_path / "motion.json")
    legs = leg_length(rotated.offsets)
    assert rotated.format == same_reference.format == "bvh:cmu-cgspeed"
    np.testing.assert_allclose(_positions(rotated) / legs, _positions(same_reference) / legs, atol=1e-3, rtol=0)
    dist = np.linalg.norm(_positions(rotated) - _positions(read_bvh(original)), axis=-1)
    print(f"bones along x vs the T-pose reading: mean {100 * dist.mean():.2f} cm, worst {100 * dist.max():.2f} cm")
    assert dist.mean() < 0.015 and dist.max() < 0.035
