"""BVH parsing (channel orders, end sites, errors) and the CMU BVH against its AMASS-layout version."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.amass import read_amass
from ikmr_cli.io.bvh import parse_bvh, read_bvh
from ikmr_cli.io.readers import MotionReadError, read_motion

TINY = """HIERARCHY
ROOT Root
{
  OFFSET 1.0 2.0 3.0
  CHANNELS 5 Xposition Zposition Yrotation Xrotation Zrotation
  JOINT Arm
  {
    OFFSET 0.0 1.0 0.0
    CHANNELS 2 Zrotation Xrotation
    End Site
    {
      OFFSET 0.0 0.5 0.0
    }
  }
  JOINT Leg
  {
    OFFSET 0.0 -1.0 0.0
    CHANNELS 3 Xrotation Yrotation Zrotation
  }
}
MOTION
Frames: 2
Frame Time: 0.01
"""
ROWS = ([10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 5.0, 15.0, 25.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def _axis(axis: str, deg: float) -> np.ndarray:
    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def test_channels_apply_in_the_order_listed(tmp_path: Path) -> None:
    path = tmp_path / "tiny.bvh"
    path.write_text(TINY + "\n".join(" ".join(map(str, r)) for r in ROWS) + "\n")
    src = parse_bvh(path)
    # the End Site is a joint after all the others, named after its parent, turning with it
    assert src.names == ("Root", "Arm", "Leg", "Arm/end") and list(src.parents) == [-1, 0, 0, 1]
    assert src.fps == pytest.approx(100)
    root = _axis("y", 30) @ _axis("x", 40) @ _axis("z", 50)
    np.testing.assert_allclose(src.global_rot[0, 0], root, atol=1e-12)
    np.testing.assert_allclose(src.global_rot[0, 1], root @ _axis("z", 60) @ _axis("x", 70), atol=1e-12)
    np.testing.assert_allclose(src.global_rot[0, 2], root @ _axis("x", 5) @ _axis("y", 15) @ _axis("z", 25),
                               atol=1e-12)
    np.testing.assert_allclose(src.root_pos, [[10.0, 2.0, 20.0], [0.0, 2.0, 0.0]])  # Y keeps its OFFSET
    np.testing.assert_allclose(src.offsets[1:], [[0, 1, 0], [0, -1, 0], [0, 0.5, 0]])
    np.testing.assert_allclose(src.global_rot[:, 3], src.global_rot[:, 1], atol=1e-12)
    assert src.translations == {} and list(src.root_offset) == [1.0, 0.0, 3.0]  # X and Z have channels


@pytest.mark.parametrize(("body", "reason"), [
    ("ROOT Root\n{\n}\n", "does not start with HIERARCHY"),
    ("HIERARCHY\nROOT Root\n{\n  OFFSET 0 0\n}\nMOTION\n", "OFFSET needs 3 finite numbers"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 2 Xposition Wrotation\n}\nMOTION\n", "bad CHANNELS"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n", "no MOTION section"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 3\nFrame Time: 0.01\n1\n2\n", "header says 3"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n1\n", "1 frame(s)"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0\n1\n2\n", "frame time 0"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\nnan\n", "NaN/Inf"),
    ("HIERARCHY\nROOT Root\n{\n  CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\nx\n", "non-number"),
])
def test_bad_files_give_one_line_errors(tmp_path: Path, body: str, reason: str) -> None:
    path = tmp_path / "bad.bvh"
    path.write_text(body)
    with pytest.raises(MotionReadError) as err:
        read_bvh(path)
    assert str(err.value).startswith(f"{path}: ") and reason in str(err.value) and "\n" not in str(err.value)


def _cmu_pairs(motions_dir: Path) -> list[tuple[Path, Path]]:
    """CMU BVH clips and the AMASS-layout file made from each (clips.json names both)."""
    clips = json.loads((motions_dir / "clips.json").read_text())["clips"]
    npz = {Path(c["file"]).name for c in clips}
    pairs = []
    for bvh in sorted((motions_dir / "cmu_bvh").glob("*.bvh")):
        parts = bvh.stem.split("_")  # cmu_02_01_walk -> cmu_02_01_walk_poses.npz or cmu_02_01_poses.npz
        name = next(n for n in (f"{bvh.stem}_poses.npz", f"{'_'.join(parts[:3])}_poses.npz") if n in npz)
        pairs.append((bvh, motions_dir / "amass_like" / name))
    return pairs


def position_difference_cm(a, b) -> np.ndarray:
    """Per-joint mean distance (cm) of two clips' joint trajectories, each put on its lowest joint."""
    pa, pb = (human_fk(m.quats, m.root_pos, m.offsets)[0] for m in (a, b))
    n = min(len(pa), len(pb))
    pa, pb = pa[:n] - [0, 0, pa[:n, :, 2].min()], pb[:n] - [0, 0, pb[:n, :, 2].min()]
    return 100 * np.linalg.norm(pa - pb, axis=-1).mean(0)


LOWER_BODY = [SMPL_JOINTS.index(n) for n in ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee",
                                             "left_ankle", "right_ankle", "left_foot", "right_foot")]


def test_cmu_bvh_agrees_with_its_amass_layout_file(motions_dir: Path) -> None:
    pairs = _cmu_pairs(motions_dir)
    assert len(pairs) == 5
    report = {}
    for bvh, npz in pairs:
        motion, ref = read_bvh(bvh), read_amass(npz)
        assert motion.num_frames == ref.num_frames and motion.fps == pytest.approx(ref.fps, rel=1e-4)
        assert motion.joints_present == SMPL_JOINTS
        np.testing.assert_allclose(motion.offsets, rest_offsets())
        np.testing.assert_allclose(np.linalg.norm(motion.quats, axis=-1), 1.0, atol=1e-9)
        diff = position_difference_cm(motion, ref)
        report[bvh.stem] = (round(float(diff.mean()), 2), motion.format)
        assert diff[LOWER_BODY].mean() < 1.5, (bvh.name, diff.round(1))
        if motion.format == "bvh:cmu-cgspeed":
            assert diff.mean() < 1.5, (bvh.name, diff.round(1))
        else:  # the hip/knee naming: that amass_like file leaves spine and neck at rest and turns each
            # collar with the shoulder joint; the rest of the body must still agree
            assert diff.mean() < 6.0, (bvh.name, diff.round(1))
    print("BVH vs amass_like, mean joint difference (cm):", report)


def test_read_motion_dispatches_bvh(motions_dir: Path) -> None:
    motion = read_motion(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh")
    assert motion.format == "bvh:cmu-cgspeed" and motion.num_frames == 343
    # z-up, on the capture floor: the feet are near z = 0 and the head above the pelvis
    pos = human_fk(motion.quats, motion.root_pos, motion.offsets)[0]
    assert abs(pos[..., 2].min()) < 0.1
    assert (pos[:, SMPL_JOINTS.index("head"), 2] > pos[:, 0, 2] + 0.3).all()
