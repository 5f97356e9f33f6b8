"""Joint-position files (SMPL-22/24, Human3.6M-17, joint-map positions form): real clips exported with the
project's own forward kinematics in HumanML3D's axes and rate, read back, and the one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.errors import InputError
from ikmr_cli.human import canonical
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS
from ikmr_cli.io.position_layouts import LAYOUTS, file_axes, positions_array
from ikmr_cli.io.positions import PositionOptions
from ikmr_cli.io.readers import MotionReadError, inspect_file, read_motion, scan_motion_files
from ikmr_cli.teacher.direct import retarget_direct

# One clip per source encoding of the shared set: AMASS layout, BVH, ASF/AMC.
CLIPS = ("amass_like/cmu_02_01_walk_poses.npz", "cmu_bvh/cmu_131_03_start_hop_stop_mj.bvh", "cmu_asf_amc/02/02_04.amc")
_J = {n: i for i, n in enumerate(SMPL_JOINTS)}


@pytest.fixture(scope="module", params=CLIPS)
def clip(request, motions_dir):
    return read_motion(motions_dir / request.param, fps=20.0)


def _save(tmp_path, motion, layout, name="clip.npy"):
    path = tmp_path / name
    np.save(path, positions_array(motion, layout).astype(np.float32))
    return path


def _rotation_deg(a, b):
    return np.degrees(Rotation.from_matrix(np.swapaxes(a, -1, -2) @ b).magnitude())


@pytest.mark.parametrize("layout", ["smpl22", "smpl24"])
def test_smpl_positions_give_the_clip_back(tmp_path, clip, layout):
    motion = read_motion(_save(tmp_path, clip, layout))
    assert motion.format == f"positions:{layout}" and motion.fps == 20.0
    assert motion.positions.assumed == ("20 fps", "y up, facing +z, floor at y = 0") and not motion.positions.derived
    want, want_rot = human_fk(clip.quats.astype(np.float64), clip.root_pos, clip.offsets)
    got, got_rot = human_fk(motion.quats, motion.root_pos, motion.offsets)
    assert np.abs(got - want).max() < 1e-4  # float32 file
    assert np.allclose(canonical.bone_lengths(motion.offsets), canonical.bone_lengths(clip.offsets), atol=1e-5)
    for joint in ("pelvis", "spine3"):  # the pelvis and chest frames are fully measured
        assert _rotation_deg(got_rot[:, _J[joint]], want_rot[:, _J[joint]]).max() < 0.1


def test_h36m_positions_derive_what_they_lack(tmp_path, clip):
    motion = read_motion(_save(tmp_path, clip, "h36m17"))
    assert set(motion.positions.derived) == {"spine1", "spine3", "left_collar", "right_collar", "left_foot", "right_foot"}
    want, got = canonical.joint_positions(clip), canonical.joint_positions(motion)
    err = np.linalg.norm(got - want, axis=-1)
    limbs = [_J[f"{s}_{n}"] for s in ("left", "right") for n in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")]
    assert err[:, limbs].mean() < 0.02 and err[:, [_J["left_foot"], _J["right_foot"]]].mean() < 0.1
    # Near the floor the toes are placed in front of the ankles with the sole level: below the ankle.
    ankles, toes = got[:, [_J["left_ankle"], _J["right_ankle"]], 2], got[:, [_J["left_foot"], _J["right_foot"]], 2]
    low = ankles - np.quantile(ankles, 0.05, axis=0) < 0.05
    assert low.any() and (toes[low] < ankles[low]).all()


def test_npz_keys_and_options_set_rate_axes_and_unit(tmp_path, clip):
    camera = positions_array(clip, "smpl22", up_axis="-y") * 1000.0  # millimetres, y down
    np.savez(tmp_path / "cam.npz", joints=camera, fps=20.0, up_axis="-y", unit_scale=0.001)
    motion = read_motion(tmp_path / "cam.npz")
    assert motion.positions.assumed == ()
    ref = read_motion(_save(tmp_path, clip, "smpl22"))
    assert np.abs(canonical.joint_positions(motion) - canonical.joint_positions(ref)).max() < 1e-4
    np.save(tmp_path / "cam.npy", camera * 0.001)
    flagged = read_motion(tmp_path / "cam.npy", positions=PositionOptions(fps=40.0, up_axis="-y"))
    assert flagged.fps == 40.0 and np.abs(flagged.root_pos - ref.root_pos).max() < 1e-4
    assert read_motion(tmp_path / "cam.npz", fps=30.0).fps == 30.0  # resampled like any clip


def _axis(up: str) -> np.ndarray:
    v = np.zeros(3)
    v["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    return v


def test_file_axes_are_proper_rotations():
    for up in ("x", "y", "z", "-x", "-y", "-z"):
        r = file_axes(Path("f.npy"), up)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0), up
        assert np.allclose(r @ _axis(up), [0, 0, 1])  # the file's up is the world's


def test_joint_map_positions_form(tmp_path, clip):
    h36m = positions_array(clip, "h36m17")
    order = np.random.default_rng(0).permutation(17)
    names = [f"kp{i}" for i in range(17)]
    np.savez(tmp_path / "mapped.npz", joints=h36m[:, order], joint_names=np.array([names[i] for i in order]))
    joints = {f"kp{i}": j for i, j in enumerate(LAYOUTS["h36m17"].joints) if j is not None}
    (tmp_path / "map.json").write_text(json.dumps({"joints": joints}))
    by_name = read_motion(tmp_path / "mapped.npz", joint_map=tmp_path / "map.json")
    where = {int(i): k for k, i in enumerate(order)}
    (tmp_path / "index.yaml").write_text("joints:\n" + "".join(f"  {where[i]}: {j}\n" for i, j in enumerate(
        LAYOUTS["h36m17"].joints) if j is not None))
    by_index = read_motion(tmp_path / "mapped.npz", joint_map=tmp_path / "index.yaml")
    ref = read_motion(_save(tmp_path, clip, "h36m17"))
    assert by_name.positions.layout == by_index.positions.layout == "joint-map"
    for m in (by_name, by_index):
        assert np.abs(canonical.joint_positions(m) - canonical.joint_positions(ref)).max() < 1e-6


def test_one_skeleton_from_median_bone_lengths(tmp_path, clip):
    """Per-frame bone-length noise (each bone scaled by its own random factor each frame) changes neither
    the skeleton nor the bone lengths of the positions the pipeline reads."""
    rng = np.random.default_rng(1)
    pos, rot = human_fk(clip.quats.astype(np.float64), clip.root_pos, clip.offsets)
    noisy = np.empty_like(pos)
    noisy[:, 0] = pos[:, 0]
    parents = canonical.PARENTS
    for j in range(1, len(SMPL_JOINTS)):  # parents come first: each bone keeps its direction
        scale = 1.0 + rng.uniform(-0.08, 0.08, size=(len(pos), 1))
        noisy[:, j] = noisy[:, parents[j]] + scale * (pos[:, j] - pos[:, parents[j]])
    np.save(tmp_path / "noisy.npy", noisy @ file_axes(tmp_path, "y"))
    motion = read_motion(tmp_path / "noisy.npy")
    assert motion.positions.bone_spread_m > 0.005
    lengths = canonical.bone_lengths(motion.offsets)
    assert np.allclose(lengths, canonical.bone_lengths(clip.offsets), rtol=0.02, atol=2e-3)
    got = canonical.joint_positions(motion)
    measured = np.linalg.norm(got[:, 1:] - got[:, parents[1:]], axis=-1)
    assert np.allclose(measured, lengths[1:], atol=1e-6)


def _errors(tmp_path, array, name="x.npy", **kw):
    np.save(tmp_path / name, array, allow_pickle=kw.pop("allow_pickle", False))
    with pytest.raises(MotionReadError) as err:
        read_motion(tmp_path / name, **kw)
    message = str(err.value)
    assert "\n" not in message and str(tmp_path / name) in message
    return message


def test_bad_arrays_get_one_line_each(tmp_path, clip):
    good = positions_array(clip, "smpl22")
    mdm = np.array({"motion": np.zeros((1, 22, 3, 10))}, dtype=object)
    assert "never unpickles" in _errors(tmp_path, mdm, allow_pickle=True) and "np.save" in _errors(
        tmp_path, mdm, allow_pickle=True)
    assert "(frames, joints, 3)" in _errors(tmp_path, good.reshape(len(good), -1))
    assert "19 joints match no known layout" in _errors(tmp_path, good[:, :19])
    nan = good.copy()
    nan[3:5, 2] = np.nan
    assert "2 frame(s) hold NaN" in _errors(tmp_path, nan)
    zero = good.copy()
    zero[:, _J["left_knee"]] = zero[:, _J["left_hip"]]
    assert "left_hip-left_knee has zero length" in _errors(tmp_path, zero)
    assert "unit" in _errors(tmp_path, good * 1000.0)
    assert "has 17 joints" in _errors(tmp_path, good, positions=PositionOptions(layout="h36m17"))
    assert "at least 2" in _errors(tmp_path, good[:1])


def test_direct_refuses_positions_and_inspect_reports_them(tmp_path, clip):
    path = _save(tmp_path, clip, "h36m17")
    with pytest.raises(InputError, match="--method direct"):
        retarget_direct(read_motion(path))
    report = inspect_file(path)
    assert report.layout == "h36m17" and report.assumed and report.bone_spread_cm < 0.01
    assert "left_foot" in report.derived and report.worst_bone
    assert scan_motion_files(tmp_path).files == [path]


def test_jittery_keypoints_are_filtered_and_clean_ones_are_not(tmp_path, clip):
    clean = read_motion(_save(tmp_path, clip, "smpl22"))
    assert clean.positions.jitter_m < 0.005 and clean.positions.smoothed_s == 0.0
    arr = positions_array(clip, "smpl22")
    np.save(tmp_path / "jitter.npy", arr + np.random.default_rng(2).normal(0.0, 0.02, arr.shape))
    noisy = read_motion(tmp_path / "jitter.npy")
    raw = read_motion(tmp_path / "jitter.npy", positions=PositionOptions(denoise=False))
    assert 0.016 < noisy.positions.jitter_m < 0.024 and noisy.positions.smoothed_s == pytest.approx(0.35)
    assert raw.positions.smoothed_s == 0.0
    want = canonical.joint_positions(clean)
    err = {k: np.linalg.norm(canonical.joint_positions(m) - want, axis=-1).mean() for k, m in (("f", noisy), ("r", raw))}
    assert err["f"] < 0.6 * err["r"] and err["f"] < 0.025
