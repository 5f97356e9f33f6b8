"""Dispatch by suffix, dataset file discovery, and the per-file summary behind ``ikmr inspect``."""

from __future__ import annotations

import importlib.util
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from ikmr_cli.human.motion import NUM_JOINTS, HumanMotion
from ikmr_cli.human.skeleton import body_height, rest_offsets
from ikmr_cli.io.readers import (
    SUPPORTED_SUFFIXES,
    MotionReadError,
    NotAMotion,
    inspect_file,
    inspect_paths,
    read_motion,
    root_travel,
    scan_motion_files,
)

# The shared set, per folder and suffix (README.md there): the AMASS layout, CMU BVH, CMU ASF/AMC,
# CMU motions on a Reallusion CC3 rig and ReActIdle's Blender-style rig.
SHARED_COUNTS = {("amass_like", ".npz"): 44, ("cmu_bvh", ".bvh"): 5, ("cmu_asf_amc", ".amc"): 45,
                 ("cmu_cc3_bvh", ".bvh"): 23, ("reactidle_bvh", ".bvh"): 10}


def _by_folder(motions_dir, files) -> Counter:
    """Motion files per (top folder, suffix)."""
    return Counter((f.relative_to(motions_dir).parts[0], f.suffix) for f in files)


def test_scan_motion_files_in_the_shared_motions(motions_dir):
    files = scan_motion_files(motions_dir).files
    assert files == sorted(files)
    listing = [p for p in motions_dir.rglob("*") if p.suffix in SUPPORTED_SUFFIXES and p.is_file()]
    assert _by_folder(motions_dir, files) == _by_folder(motions_dir, listing) == SHARED_COUNTS


def test_scan_motion_files_skips_shape_files(tmp_path):
    (tmp_path / "sub" / "deeper").mkdir(parents=True)
    for name in ("a_poses.npz", "sub/shape.npz", "sub/b_stagei.npz", "sub/c_stageii.npz", "sub/deeper/d.BVH",
                 "e.amc", "e.asf", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    names = [p.relative_to(tmp_path).as_posix() for p in scan_motion_files(tmp_path).files]
    assert names == ["a_poses.npz", "e.amc", "sub/c_stageii.npz", "sub/deeper/d.BVH"]
    assert scan_motion_files(tmp_path / "e.asf").files == [tmp_path / "e.asf"]  # a file is kept as given


def test_read_motion_dispatches_npz(motions_dir):
    motion = read_motion(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz")
    assert isinstance(motion, HumanMotion) and motion.format == "amass-smplh"


def test_read_motion_errors(tmp_path):
    with pytest.raises(MotionReadError, match="no such file"):
        read_motion(tmp_path / "absent.bvh")
    (tmp_path / "clip.fbx").write_bytes(b"Kaydara FBX Binary")
    with pytest.raises(MotionReadError, match="unsupported file type '.fbx'"):
        read_motion(tmp_path / "clip.fbx")
    (tmp_path / "shape.npz").write_bytes(b"")
    with pytest.raises(NotAMotion):
        read_motion(tmp_path / "shape.npz")


@pytest.mark.skipif(importlib.util.find_spec("ikmr_cli.io.bvh") is None, reason="the BVH reader is absent")
def test_read_motion_dispatches_bvh(motions_dir):
    motion = read_motion(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh")
    assert motion.num_frames > 1 and motion.quats.shape[1:] == (NUM_JOINTS, 4)


@pytest.mark.skipif(importlib.util.find_spec("ikmr_cli.io.asf_amc") is None, reason="the ASF/AMC reader is absent")
def test_read_motion_dispatches_amc(motions_dir):
    motion = read_motion(motions_dir / "cmu_asf_amc" / "02" / "02_02.amc")
    assert motion.num_frames > 1 and motion.quats.shape[1:] == (NUM_JOINTS, 4)


def test_root_travel_is_the_horizontal_path_length():
    t = np.linspace(0.0, 1.0, 101)
    # out 3 m along x, back 1 m, bobbing in z: 4 m of horizontal path
    x = np.where(t <= 0.75, 4.0 * t, 3.0 - 4.0 * (t - 0.75))
    root = np.stack([x, np.zeros_like(t), 0.9 + 0.05 * np.sin(20 * t)], axis=1)
    motion = HumanMotion(fps=100.0, root_pos=root, quats=np.zeros((101, NUM_JOINTS, 4)), offsets=rest_offsets())
    assert root_travel(motion) == pytest.approx(4.0)


def test_inspect_file_summary(motions_dir):
    path = motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz"
    report = inspect_file(path)
    motion = read_motion(path)
    assert report.error is None and report.format == "amass-smplh" and report.frames == motion.num_frames
    assert report.fps == motion.fps and report.duration_s == pytest.approx(motion.num_frames / motion.fps)
    assert report.body_height_m == pytest.approx(body_height(rest_offsets()))
    assert 2.0 < report.root_travel_m < 5.0 and len(report.joints_present) == NUM_JOINTS


def test_inspect_paths_reports_errors_and_notices(tmp_path, motions_dir):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad_poses.npz").write_text("not a zip")
    (tmp_path / "01_stagei.npz").write_bytes(b"")
    good = motions_dir / "amass_like" / "amp_humanoid_run_poses.npz"
    reports = inspect_paths([good, tmp_path / "bad_poses.npz", tmp_path / "01_stagei.npz", tmp_path / "empty"])
    assert [r.error is None for r in reports] == [True, False, True, False]
    assert "not an .npz archive" in reports[1].error and "bad_poses.npz" in reports[1].error
    assert reports[2].notice is not None and reports[2].frames is None
    assert "no motion files" in reports[3].error


def test_scan_motion_files_follows_linked_folders_once(tmp_path):
    data = tmp_path / "data" / "CMU" / "01"
    data.mkdir(parents=True)
    (data / "a_poses.npz").write_bytes(b"")
    (tmp_path / "set").mkdir()
    (tmp_path / "set" / "CMU").symlink_to(tmp_path / "data" / "CMU", target_is_directory=True)
    (data / "loop").symlink_to(tmp_path / "set", target_is_directory=True)  # a link back up the tree
    names = [p.relative_to(tmp_path / "set").as_posix() for p in scan_motion_files(tmp_path / "set").files]
    assert names == ["CMU/01/a_poses.npz"]


def test_links_that_lead_nowhere_are_named_with_the_reason(tmp_path):
    (tmp_path / "set" / "S1").mkdir(parents=True)
    (tmp_path / "set" / "S1" / "a.bvh").write_text("")
    (tmp_path / "set" / "gone.bvh").symlink_to(tmp_path / "nowhere.bvh")
    (tmp_path / "set" / "self.bvh").symlink_to(tmp_path / "set" / "self.bvh")
    (tmp_path / "set" / "S1" / "up").symlink_to(tmp_path / "set", target_is_directory=True)
    tree = scan_motion_files(tmp_path / "set")
    assert tree.files == [tmp_path / "set" / "S1" / "a.bvh"]
    reasons = {p.relative_to(tmp_path / "set").as_posix(): why for p, why in tree.broken}
    assert reasons["gone.bvh"].startswith("dangling link") and reasons["self.bvh"] == "link loop"
    assert reasons["S1/up"].startswith("link loop") and len(reasons) == 3


def test_a_leading_reference_pose_is_dropped(motions_dir: Path, capsys: pytest.CaptureFixture) -> None:
    """Several CC3 re-exports start with the rig 1.7-2.5 m away from the motion (a bind pose as frame 0):
    that frame is dropped with a notice; a clip that starts moving normally keeps every frame."""
    from ikmr_cli.io.bvh import parse_bvh

    path = motions_dir / "cmu_cc3_bvh" / "007_04.bvh"
    motion = read_motion(path)
    assert motion.num_frames == len(parse_bvh(path).root_pos) - 1
    assert "reference pose" in capsys.readouterr().err
    steps = np.linalg.norm(np.diff(motion.root_pos, axis=0), axis=-1)
    assert steps.max() < 0.1
    clean = motions_dir / "cmu_cc3_bvh" / "007_01.bvh"
    assert read_motion(clean).num_frames == len(parse_bvh(clean).root_pos)


def test_inspect_names_a_dangling_link_and_reads_the_rest(tmp_path, motions_dir) -> None:
    from ikmr_cli.io.readers import inspect_paths

    (tmp_path / "walk.bvh").symlink_to(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh")
    (tmp_path / "gone.bvh").symlink_to(tmp_path / "nowhere.bvh")
    reports = inspect_paths([tmp_path])
    assert [r.error for r in reports] == [None, None]
    notice = next(r.notice for r in reports if r.path.endswith("gone.bvh"))
    assert "dangling" in notice and "skipped" in notice
    assert any(r.frames for r in reports)
