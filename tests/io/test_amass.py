"""AMASS reader: every shared clip loads, the layouts agree, and each kind of broken file is named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from pytorch_kinematics import transforms as tf
from scipy.spatial.transform import Rotation

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.amass import axis_angle_quaternions, read_amass
from ikmr_cli.io.readers import MotionReadError, NotAMotion


@pytest.fixture(scope="module")
def walk(motions_dir) -> dict:
    with np.load(motions_dir / "amass_like" / "cmu_02_01_walk_poses.npz") as npz:
        return {k: npz[k] for k in npz.files}


def test_every_shared_clip_loads(motions_dir):
    clips = json.loads((motions_dir / "clips.json").read_text())["clips"]
    assert len(clips) == 44
    neutral = rest_offsets("neutral")
    for clip in clips:
        path = motions_dir / clip["file"]
        motion = read_amass(path)
        with np.load(path) as npz:
            trans, poses = npz["trans"], npz["poses"]
        assert motion.format == "amass-smplh" and motion.source == str(path)
        assert motion.num_frames == clip["frames"] and motion.fps == pytest.approx(clip["fps"])
        assert motion.quats.shape == (clip["frames"], NUM_JOINTS, 4) and motion.joints_present == SMPL_JOINTS
        np.testing.assert_allclose(np.linalg.norm(motion.quats, axis=-1), 1.0, atol=1e-12)
        np.testing.assert_allclose(motion.offsets, neutral)
        np.testing.assert_allclose(motion.root_pos, trans + neutral[0])
        got = Rotation.from_quat(motion.quats[::50].reshape(-1, 4), scalar_first=True)
        want = Rotation.from_rotvec(poses[::50, : 3 * NUM_JOINTS].reshape(-1, 3))
        assert np.all((got.inv() * want).magnitude() < 1e-9)


def test_smplx_and_smpl_layouts_read_the_same_motion(tmp_path, walk):
    poses, frames = walk["poses"], walk["poses"].shape[0]
    smplh = read_amass(_save(tmp_path / "h.npz", walk))
    smplx = {"pose_body": poses[:, 3:66], "root_orient": poses[:, :3], "trans": walk["trans"],
             "betas": np.zeros(16), "gender": np.array(b"neutral"), "mocap_frame_rate": np.array(120.0),
             "pose_jaw": np.zeros((frames, 3)), "poses": np.concatenate([poses[:, :66], np.zeros((frames, 99))], 1)}
    smplx_poses = {k: smplx[k] for k in ("poses", "trans", "betas", "gender", "mocap_frame_rate")}
    smpl = {"poses": np.concatenate([poses[:, :66], np.zeros((frames, 6))], 1), "trans": walk["trans"],
            "mocap_framerate": 120.0}
    for name, arrays, fmt in [("x.npz", smplx, "amass-smplx"), ("xp.npz", smplx_poses, "amass-smplx"),
                              ("s.npz", smpl, "smpl")]:
        motion = read_amass(_save(tmp_path / name, arrays))
        assert motion.format == fmt and motion.fps == 120.0 and motion.gender == "neutral"
        np.testing.assert_allclose(motion.quats, smplh.quats)
        np.testing.assert_allclose(motion.root_pos, smplh.root_pos)


def test_gender_and_betas_shape_the_skeleton(tmp_path, walk):
    betas = np.zeros((1, 10))
    betas[0, 0] = 1.0
    motion = read_amass(_save(tmp_path / "tall.npz", {**walk, "gender": np.array(b"female"), "betas": betas}))
    assert motion.gender == "female" and motion.betas.shape == (10,)
    np.testing.assert_allclose(motion.offsets, rest_offsets("female") * 1.76 / 1.66)
    np.testing.assert_allclose(motion.root_pos, walk["trans"] + motion.offsets[0])


def test_body_model_file_sets_the_skeleton(tmp_path, walk):
    rng = np.random.default_rng(0)
    regressor = rng.random((52, 30))
    regressor /= regressor.sum(1, keepdims=True)
    model = {"J_regressor": regressor, "v_template": rng.normal(size=(30, 3)),
             "shapedirs": rng.normal(scale=0.02, size=(30, 3, 16))}
    np.savez(tmp_path / "smplh_model.npz", **model)
    betas = np.full(16, 0.5)
    motion = read_amass(_save(tmp_path / "m.npz", {**walk, "betas": betas}), body_model=tmp_path / "smplh_model.npz")
    joints = regressor[:NUM_JOINTS] @ (model["v_template"] + model["shapedirs"] @ betas)
    np.testing.assert_allclose(motion.offsets[0], joints[0], atol=1e-12)
    np.testing.assert_allclose(motion.root_pos, walk["trans"] + joints[0], atol=1e-12)


@pytest.mark.parametrize("name", ["01_stagei.npz", "shape.npz"])
def test_shape_files_are_not_motions(tmp_path, walk, name):
    with pytest.raises(NotAMotion, match="not a motion"):
        read_amass(_save(tmp_path / name, {"betas": walk["betas"], "gender": walk["gender"]}))


def _save(path: Path, arrays: dict) -> Path:
    np.savez(path, **arrays)
    return path


def _with(**changes):
    """A case: the walk clip with some arrays replaced (None drops the key)."""
    def make(path: Path, walk: dict) -> None:
        arrays = {**walk, **changes}
        _save(path, {k: v(walk) if callable(v) else v for k, v in arrays.items() if v is not None})
    return make


def _nan_at(key: str, value: float):
    def edit(walk: dict) -> np.ndarray:
        arr = walk[key].copy()
        arr[1, 2] = value
        return arr
    return edit


def _raw(content: bytes):
    return lambda path, walk: path.write_bytes(content)


def _truncated(path: Path, walk: dict) -> None:
    _save(path, walk)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _npy(path: Path, walk: dict) -> None:
    with path.open("wb") as f:
        np.save(f, walk["poses"])


# name -> (writer of the broken file, words its error must contain)
BROKEN = {
    "missing_trans": (_with(trans=None), "missing key 'trans'"),
    "missing_poses": (_with(poses=None), "missing key 'poses'"),
    "missing_fps": (_with(mocap_framerate=None), "missing key 'mocap_framerate'"),
    "smplx_missing_root": (_with(poses=None, pose_body=lambda w: w["poses"][:, 3:66]), "missing key 'root_orient'"),
    "poses_width": (_with(poses=lambda w: w["poses"][:, :100]), "'poses' has shape"),
    "poses_1d": (_with(poses=lambda w: w["poses"][0]), "'poses' has shape"),
    "trans_shape": (_with(trans=lambda w: w["trans"][:, :2]), "'trans' has shape"),
    "trans_length": (_with(trans=lambda w: w["trans"][:-5]), "'trans' has shape"),
    "betas_shape": (_with(betas=np.zeros((3, 16))), "'betas' has shape"),
    "poses_text": (_with(poses=np.array(["a", "b"])), "must be numeric"),
    "nan_poses": (_with(poses=_nan_at("poses", np.nan)), "NaN/Inf"),
    "inf_trans": (_with(trans=_nan_at("trans", np.inf)), "NaN/Inf"),
    "nan_fps": (_with(mocap_framerate=np.nan), "NaN/Inf"),
    "zero_frames": (_with(poses=lambda w: w["poses"][:0], trans=lambda w: w["trans"][:0]), "0 frame"),
    "one_frame": (_with(poses=lambda w: w["poses"][:1], trans=lambda w: w["trans"][:1]), "1 frame"),
    "fps_zero": (_with(mocap_framerate=0.0), "frame rate 0"),
    "fps_negative": (_with(mocap_framerate=-120.0), "frame rate -120"),
    "fps_absurd": (_with(mocap_framerate=5000.0), "frame rate 5000"),
    "fps_array": (_with(mocap_framerate=np.array([120.0, 60.0])), "must be one number"),
    "gender_unknown": (_with(gender=np.array("robot")), "unknown gender"),
    "gender_object": (_with(gender=np.array({"g": "male"}, dtype=object)), "'gender' is an object array"),
    "poses_object": (_with(poses=np.array([None, 1.0], dtype=object)), "would need pickle"),
    "not_npz": (_raw(b"poses,trans\n0,0\n"), "not an .npz archive"),
    "empty": (_raw(b""), "not an .npz archive"),
    "npy_named_npz": (_npy, "not an .npz archive"),
    "truncated": (_truncated, "unreadable .npz"),
}


def write_broken(dirpath: Path, walk: dict, name: str) -> tuple[Path, str]:
    """Write case ``name`` as ``dirpath/<name>_poses.npz``; returns the path and the expected words."""
    make, words = BROKEN[name]
    path = dirpath / f"{name}_poses.npz"
    make(path, walk)
    return path, words


@pytest.mark.parametrize("name", BROKEN)
def test_broken_files_give_one_line_naming_the_file(tmp_path, walk, name):
    path, words = write_broken(tmp_path, walk, name)
    with pytest.raises(MotionReadError) as err:
        read_amass(path)
    message = str(err.value)
    assert message.startswith(str(path)) and words in message and "\n" not in message


def test_missing_file(tmp_path):
    with pytest.raises(MotionReadError, match="no such file"):
        read_amass(tmp_path / "absent.npz")


@pytest.mark.parametrize("fps", [30.0, 40.0, 50.0, 120.0])
@pytest.mark.parametrize("capture", [None, 120.0])  # the file's own 120.0048 fps; the same frames at 120
def test_reading_at_a_rate_equals_resampling(tmp_path, walk, fps, capture):
    """``read_motion(..., fps=)`` picks captured frames where the ratio is whole, else resamples."""
    from ikmr_cli.human.resample import resample
    from ikmr_cli.io.readers import read_motion

    path = tmp_path / "walk_poses.npz"
    np.savez(path, **(walk | ({} if capture is None else {"mocap_framerate": np.array(capture)})))
    full = read_amass(path)
    at = read_motion(path, fps=fps)
    want = resample(full, fps)
    assert at.fps == fps and at.num_frames == want.num_frames
    np.testing.assert_allclose(at.root_pos, want.root_pos, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(at.quats * want.quats, axis=-1)), 1.0, atol=1e-9)


def test_hand_poses_are_not_read(tmp_path, walk):
    """NaN in the hand columns of SMPL-H poses (ignored joints) does not stop the clip."""
    poses = walk["poses"].copy()
    poses[:, 100] = np.nan
    path = tmp_path / "hands_poses.npz"
    np.savez(path, **(walk | {"poses": poses}))
    motion = read_amass(path)
    assert np.isfinite(motion.quats).all() and motion.num_frames == len(poses)


def test_axis_angle_quaternions_are_pytorch_kinematics_bit_for_bit(walk):
    """The reader's compiled conversion gives ``axis_angle_to_quaternion``'s quaternions to the last bit,
    on a real clip's poses and on tiny, zero and large rotations (the small-angle series included)."""
    rng = np.random.default_rng(2)
    scale = rng.choice([0.0, 1e-9, 1e-6, 1e-3, 1.0, 10.0], size=(400, NUM_JOINTS, 1))
    for pose in (walk["poses"][:, :3 * NUM_JOINTS].reshape(-1, NUM_JOINTS, 3).astype(np.float64),
                 rng.normal(size=(400, NUM_JOINTS, 3)) * scale):
        want = tf.axis_angle_to_quaternion(torch.from_numpy(pose)).numpy()
        assert axis_angle_quaternions(pose).tobytes() == want.tobytes()
