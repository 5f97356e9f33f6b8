"""The native trajectory NPZ: round trip, atomic writes, and clear errors on bad files."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from ikmr_cli.io.native import TrajectoryReadError, read_native, write_native
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.g1 import load_spec
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import trajectory_arrays

PROVENANCE = {"source": "CMU/01/01_01_poses.npz", "ikmr_version": "0.1.0", "checkpoint_sha256": "ab" * 32}


@pytest.fixture(scope="module")
def kin() -> G1Kinematics:
    return G1Kinematics(dtype=torch.float64)


@pytest.fixture(scope="module")
def motion() -> RobotMotion:
    spec = load_spec()
    rng = np.random.default_rng(7)
    t = 25
    dof_pos = np.clip(np.cumsum(rng.normal(scale=0.02, size=(t, 29)), axis=0), spec.lower, spec.upper)
    root_quat = Rotation.from_rotvec(np.outer(np.arange(t) / 30.0, [0.0, 0.0, 1.0])).as_quat(
        scalar_first=True
    )
    root_pos = np.column_stack([np.linspace(0, 1, t), np.zeros(t), np.full(t, 0.78)])
    return RobotMotion(fps=30.0, root_pos=root_pos, root_quat=root_quat, dof_pos=dof_pos, source="x")


@pytest.fixture()
def written(tmp_path: Path, motion: RobotMotion, kin: G1Kinematics) -> Path:
    return write_native(tmp_path / "clip.npz", motion, provenance=PROVENANCE, kin=kin)


def _rewrite(src: Path, dst: Path, **changes: np.ndarray | None) -> Path:
    """Copy an npz with entries replaced (or dropped where the value is None)."""
    with np.load(src, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    np.savez(dst, **data)
    return dst


def test_round_trip(written: Path, motion: RobotMotion) -> None:
    back, provenance = read_native(written)
    assert provenance == PROVENANCE
    assert back.source == PROVENANCE["source"] and back.fps == motion.fps
    np.testing.assert_allclose(back.dof_pos, motion.dof_pos, atol=1e-6)
    np.testing.assert_allclose(back.root_pos, motion.root_pos, atol=1e-6)
    np.testing.assert_allclose(back.root_quat, motion.root_quat, atol=1e-6)
    with np.load(written, allow_pickle=False) as npz:
        assert npz["joint_names"].dtype.kind == "U" and npz["source"].dtype.kind == "U"
        assert npz["body_pos_w"].shape == (25, 30, 3)
        np.testing.assert_allclose(
            npz["dof_vel"][1:-1], (motion.dof_pos[2:] - motion.dof_pos[:-2]) * 15.0, atol=1e-5
        )


def test_write_is_atomic_and_overwrites(
    tmp_path: Path, written: Path, motion: RobotMotion, kin: G1Kinematics
) -> None:
    again = write_native(written, motion, provenance={**PROVENANCE, "method": "ik"}, kin=kin)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.npz"]
    assert read_native(again)[1]["method"] == "ik"
    nested = write_native(tmp_path / "a" / "b" / "c.npz", motion, provenance=PROVENANCE, kin=kin)
    assert nested.is_file()


def test_precomputed_arrays_are_written_as_given(tmp_path: Path, motion: RobotMotion, kin: G1Kinematics,
                                                 written: Path) -> None:
    """The converter passes the arrays it computed once per clip; the file is the same as computing them here."""
    arrays = trajectory_arrays(motion, kin)
    given = write_native(tmp_path / "given.npz", motion, provenance=PROVENANCE, arrays=arrays)
    assert "source" not in arrays  # the caller's dict is not changed
    with np.load(given, allow_pickle=False) as a, np.load(written, allow_pickle=False) as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])


def test_write_needs_provenance(tmp_path: Path, motion: RobotMotion, kin: G1Kinematics) -> None:
    with pytest.raises(ValueError, match="checkpoint_sha256"):
        write_native(tmp_path / "c.npz", motion, provenance={"source": "s", "ikmr_version": "v"}, kin=kin)
    with pytest.raises(ValueError, match="clash"):
        write_native(tmp_path / "c.npz", motion, provenance={**PROVENANCE, "dof_pos": "x"}, kin=kin)
    assert not list(tmp_path.iterdir())


def _bad_files(src: Path, tmp: Path) -> dict[str, tuple[Path, str]]:
    truncated = tmp / "truncated.npz"
    truncated.write_bytes(src.read_bytes()[:300])
    text = tmp / "text.npz"
    text.write_text("fps,dof_pos\n30,0\n")
    single = tmp / "single.npz"
    with single.open("wb") as f:
        np.save(f, np.zeros(3))
    with np.load(src, allow_pickle=False) as npz:
        dof_pos, root_quat = npz["dof_pos"], npz["root_quat"]
    return {
        "missing": (
            _rewrite(src, tmp / "missing.npz", dof_vel=None, body_quat_w=None),
            "missing key.*dof_vel, body_quat_w",
        ),
        "shape": (_rewrite(src, tmp / "shape.npz", dof_pos=dof_pos[:, :28]), r"dof_pos has shape \(25, 28\)"),
        "frames": (
            _rewrite(src, tmp / "frames.npz", root_pos=np.zeros((24, 3), np.float32)),
            "root_pos has shape",
        ),
        "dtype": (
            _rewrite(src, tmp / "dtype.npz", dof_pos=dof_pos.astype(np.int32)),
            "dof_pos has dtype int32",
        ),
        "nan": (
            _rewrite(src, tmp / "nan.npz", root_quat=np.where(root_quat > 2, 0, np.nan)),
            "root_quat holds NaN",
        ),
        "quat": (_rewrite(src, tmp / "quat.npz", root_quat=2 * root_quat), "not unit length"),
        "fps": (_rewrite(src, tmp / "fps.npz", fps=np.array(0.0)), "fps must be one positive number"),
        "names": (
            _rewrite(src, tmp / "names.npz", joint_names=np.array(sorted(npz_names(src)))),
            "dof_order",
        ),
        "object": (
            _rewrite(src, tmp / "object.npz", source=np.array([{"a": 1}], dtype=object)),
            "would need pickle",
        ),
        "truncated": (truncated, "unreadable .npz"),
        "text": (text, r"not an \.npz archive"),
        "single": (single, r"not an \.npz archive"),
        "directory": (tmp, "unreadable .npz"),
        "absent": (tmp / "absent.npz", "no such file"),
    }


def npz_names(src: Path) -> np.ndarray:
    with np.load(src, allow_pickle=False) as npz:
        return npz["joint_names"]


def test_bad_files_raise_one_line_errors_naming_the_file(tmp_path: Path, written: Path) -> None:
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    for case, (path, reason) in _bad_files(written, bad_dir).items():
        with pytest.raises(TrajectoryReadError, match=reason) as err:
            read_native(path)
        message = str(err.value)
        assert message.startswith(f"{path}: ") and "\n" not in message, case


def test_foot_contacts_round_trip_and_are_checked(tmp_path: Path, motion: RobotMotion, kin: G1Kinematics) -> None:
    contacts = np.zeros((motion.num_frames, 2), bool)
    contacts[:10, 0] = contacts[5:, 1] = True
    path = write_native(tmp_path / "c.npz", replace(motion, contacts=contacts), provenance=PROVENANCE, kin=kin)
    back, prov = read_native(path)
    np.testing.assert_array_equal(back.contacts, contacts)
    assert "contacts" not in prov
    assert read_native(write_native(tmp_path / "none.npz", motion, provenance=PROVENANCE, kin=kin))[0].contacts is None
    with np.load(path) as z:
        data = dict(z)
    np.savez(tmp_path / "bad.npz", **(data | {"contacts": contacts.astype(np.float32)}))
    with pytest.raises(TrajectoryReadError, match="contacts must be a"):
        read_native(tmp_path / "bad.npz")
