"""``ikmr inspect``: every shared motion file, and a directory of broken files named one by one."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app

runner = CliRunner()


def _inspect(*args: str | Path):
    return runner.invoke(app, ["inspect", *map(str, args)])


# The shared set per folder and suffix (its README.md): AMASS layout, CMU BVH, CMU ASF/AMC, CMU motions
# on a Reallusion CC3 rig, ReActIdle's Blender-style rig.
SHARED_COUNTS = {("amass_like", ".npz"): 44, ("cmu_bvh", ".bvh"): 5, ("cmu_asf_amc", ".amc"): 45,
                 ("cmu_cc3_bvh", ".bvh"): 23, ("reactidle_bvh", ".bvh"): 10}
RIG_FORMATS = {"cmu_bvh": ("bvh:cmu-cgspeed", "bvh:cmu-cgspeed-hip-knee"), "cmu_asf_amc": ("amc:cmu-asf",),
               "cmu_cc3_bvh": ("bvh:reallusion-cc3",), "reactidle_bvh": ("bvh:blender",)}


def test_inspect_every_shared_motion(motions_dir):
    """Every shared file (127: AMASS-like npz, CMU BVH and ASF/AMC, CC3 and Blender-style BVH) in one
    call, none needing a joint map; the npz agree with clips.json, the rigs with their naming scheme."""
    result = _inspect(motions_dir, "--json")
    assert result.exit_code == 0, result.output
    reports = json.loads(result.stdout)
    def by_folder(paths) -> Counter:
        return Counter((Path(p).relative_to(motions_dir).parts[0], Path(p).suffix) for p in paths)
    listing = [p for p in motions_dir.rglob("*") if p.suffix in (".npz", ".bvh", ".amc") and p.is_file()]
    assert by_folder(r["path"] for r in reports) == by_folder(listing) == SHARED_COUNTS
    assert all(r["error"] is None and r["frames"] > 1 and r["duration_s"] > 0 for r in reports)
    clips = {str(motions_dir / c["file"]): c for c in json.loads((motions_dir / "clips.json").read_text())["clips"]}
    for r in (r for r in reports if r["path"].endswith(".npz")):
        clip = clips[r["path"]]
        assert r["format"] == "amass-smplh" and r["frames"] == clip["frames"]
        assert r["fps"] == pytest.approx(clip["fps"]) and r["duration_s"] == pytest.approx(clip["frames"] / clip["fps"])
        assert 1.4 < r["body_height_m"] < 1.6 and r["root_travel_m"] >= 0.0 and len(r["joints_present"]) == 22
    for r in (r for r in reports if not r["path"].endswith(".npz")):
        folder = Path(r["path"]).relative_to(motions_dir).parts[0]
        assert r["format"] in RIG_FORMATS[folder], r
        assert {"pelvis", "head", "left_wrist", "right_ankle"} <= set(r["joints_present"]), r


def _broken_dir(root: Path, walk: Path) -> list[str]:
    """A folder with one good clip and one file per kind of breakage; returns the bad files' names."""
    root.mkdir()
    with np.load(walk) as npz:
        good = {k: npz[k] for k in npz.files}
    np.savez(root / "good_poses.npz", **good)
    cases = {
        "missing_trans": {k: v for k, v in good.items() if k != "trans"},
        "wrong_shape": {**good, "poses": good["poses"][:, :70]},
        "nan": {**good, "trans": np.full_like(good["trans"], np.nan)},
        "one_frame": {**good, "poses": good["poses"][:1], "trans": good["trans"][:1]},
        "fps_zero": {**good, "mocap_framerate": 0.0},
        "fps_absurd": {**good, "mocap_framerate": 1e6},
        "pickled": {**good, "betas": np.array([{"beta": 1}], dtype=object)},
    }
    for name, arrays in cases.items():
        np.savez(root / f"{name}_poses.npz", **arrays)
    (root / "text_poses.npz").write_text("this is not an archive")
    (root / "truncated_poses.npz").write_bytes((root / "good_poses.npz").read_bytes()[:500])
    (root / "garbage.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    (root / "shape.npz").write_bytes(b"")  # not a motion: not reported by directory expansion
    return sorted([f"{n}_poses.npz" for n in cases] + ["text_poses.npz", "truncated_poses.npz", "garbage.bvh"])


def test_inspect_names_each_broken_file(tmp_path, motions_dir):
    bad = _broken_dir(tmp_path / "broken", motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz")
    result = _inspect(tmp_path / "broken")
    assert result.exit_code != 0
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert sorted(Path(line[len("error: "):].split(": ")[0]).name for line in errors) == bad
    assert result.stdout.count("good_poses.npz: amass-smplh") == 1

    as_json = _inspect(tmp_path / "broken", "--json")
    assert as_json.exit_code != 0
    reports = {Path(r["path"]).name: r for r in json.loads(as_json.stdout)}
    assert sorted(reports) == sorted([*bad, "good_poses.npz"])
    assert reports.pop("good_poses.npz")["error"] is None
    assert all(r["error"] and r["frames"] is None and r["path"] in r["error"] for r in reports.values())


def test_inspect_missing_path_and_notice(tmp_path, motions_dir):
    (tmp_path / "01_stagei.npz").write_bytes(b"")
    result = _inspect(motions_dir / "amass_like" / "amp_humanoid_hop_poses.npz", tmp_path / "01_stagei.npz")
    assert result.exit_code == 0 and "notice:" in result.stderr and "297 frames" in result.stdout
    missing = _inspect(tmp_path / "absent.npz")
    assert missing.exit_code != 0 and "no such file" in missing.stderr


def test_inspect_with_a_bad_body_model(tmp_path, motions_dir):
    (tmp_path / "model.npz").write_text("not a model")
    result = _inspect(motions_dir / "amass_like" / "amp_humanoid_hop_poses.npz", "--body-model", tmp_path / "model.npz")
    assert result.exit_code == 2 and "model.npz: not an .npz archive" in result.stderr
