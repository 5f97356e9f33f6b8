"""ASF/AMC parsing (units, bone axes, dof and root orders, errors) and CMU clips against their
AMASS-layout versions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS
from ikmr_cli.io.amass import read_amass
from ikmr_cli.io.asf_amc import parse_amc, parse_asf, read_amc, source_motion
from ikmr_cli.io.readers import MotionReadError, read_motion
from ikmr_cli.io.rig_units import CMU_UNIT_M

ASF = """# tiny skeleton
:version 1.10
:units
  mass 1.0
  length 1.0
  angle deg
:root
   order TX TY TZ RZ RY RX
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rx
    limits (-180 180)
  end
  begin
     id 2
     name b
     direction 0 1 0
     length 1
     axis 0 0 0 XYZ
    dof rz ry
    limits (-180 180)
           (-180 180)
  end
:hierarchy
  begin
    root a
    a b
  end
"""
AMC = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 1 2 3 10 20 30\na 90\nb 30 40\n2\nroot 0 0 0 0 0 0\na 0\nb 0 0\n"


def _axis(axis: str, deg: float) -> np.ndarray:
    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def test_bone_axes_and_dof_orders(tmp_path: Path) -> None:
    (tmp_path / "s.asf").write_text(ASF)
    (tmp_path / "s_01.amc").write_text(AMC)
    skeleton = parse_asf(tmp_path / "s.asf")
    assert skeleton.unit_m == pytest.approx(0.0254) and skeleton.degrees
    values, degrees = parse_amc(tmp_path / "s_01.amc", skeleton)
    src = source_motion(skeleton, values, degrees, fps=120.0)
    assert src.names == ("root", "a", "b") and list(src.parents) == [-1, 0, 1]
    root = _axis("x", 30) @ _axis("y", 20) @ _axis("z", 10)  # RZ first, about fixed axes
    np.testing.assert_allclose(src.global_rot[0, 0], root, atol=1e-12)
    # bone a turns about its local x axis, which its axis frame Rz(90) puts along the world y axis
    np.testing.assert_allclose(src.global_rot[0, 1], root @ _axis("y", 90), atol=1e-12)
    np.testing.assert_allclose(src.global_rot[0, 2], root @ _axis("y", 90) @ _axis("y", 40) @ _axis("z", 30),
                               atol=1e-12)
    np.testing.assert_allclose(src.root_pos[0], [1, 2, 3])
    np.testing.assert_allclose(src.offsets, [[0, 0, 0], [0, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(src.global_rot[1], np.eye(3)[None].repeat(3, 0), atol=1e-12)


@pytest.mark.parametrize(("amc", "reason"), [
    (AMC.replace("a 90", "c 90"), "bone 'c' is not in the ASF skeleton"),
    (AMC.replace("a 90", "a 90 1"), "bone 'a' has 2 values, the ASF gives it 1 dof"),
    (AMC.replace("2\nroot 0 0 0 0 0 0\na 0\n", "2\nroot 0 0 0 0 0 0\n"), "does not list the same bones"),
    (AMC.replace("b 0 0", "b 0 nan"), "NaN/Inf"),
    (":DEGREES\n1\nroot 1 2 3 10 20 30\n", "at least 2 numbered frames"),
])
def test_bad_amc_gives_one_line_errors(tmp_path: Path, amc: str, reason: str) -> None:
    (tmp_path / "s.asf").write_text(ASF)
    (tmp_path / "s_01.amc").write_text(amc)
    with pytest.raises(MotionReadError) as err:
        read_amc(tmp_path / "s_01.amc")
    assert str(err.value).startswith(str(tmp_path)) and reason in str(err.value) and "\n" not in str(err.value)


def test_missing_or_broken_skeleton(tmp_path: Path) -> None:
    (tmp_path / "s_01.amc").write_text(AMC)
    with pytest.raises(MotionReadError, match="no skeleton s.asf beside it .* pass --asf FILE"):
        read_amc(tmp_path / "s_01.amc")
    (tmp_path / "other.asf").write_text(ASF.replace(":hierarchy", ":hierarchy_"))
    with pytest.raises(MotionReadError, match="other.asf: not an ASF skeleton \\(no :hierarchy section\\)"):
        read_amc(tmp_path / "s_01.amc")


def position_difference_cm(a, b) -> np.ndarray:
    """Per-joint mean distance (cm) of two clips' joint trajectories, each put on its lowest joint."""
    pa, pb = (human_fk(m.quats, m.root_pos, m.offsets)[0] for m in (a, b))
    n = min(len(pa), len(pb))
    pa, pb = pa[:n] - [0, 0, pa[:n, :, 2].min()], pb[:n] - [0, 0, pb[:n, :, 2].min()]
    return 100 * np.linalg.norm(pa - pb, axis=-1).mean(0)


# one clip of each subject (all 34 clips: see the report's figures)
CLIPS = ["01/01_14", "02/02_02", "03/03_01", "05/05_11", "07/07_05", "09/09_06", "131/131_04", "135/135_04"]


@pytest.mark.parametrize("clip", CLIPS)
def test_cmu_amc_agrees_with_its_amass_layout_file(motions_dir: Path, clip: str) -> None:
    amc = motions_dir / "cmu_asf_amc" / f"{clip}.amc"
    motion = read_amc(amc)
    ref = read_amass(motions_dir / "amass_like" / f"cmu_{amc.stem}_poses.npz")
    assert motion.format == "amc:cmu-asf" and motion.joints_present == SMPL_JOINTS
    assert motion.num_frames == ref.num_frames and motion.fps == ref.fps == 120.0
    diff = position_difference_cm(motion, ref)
    print(f"{amc.stem}: ASF/AMC vs amass_like mean joint difference {diff.mean():.2f} cm")
    assert diff.mean() < 1.5, diff.round(1)


def test_explicit_asf_and_dispatch(motions_dir: Path, tmp_path: Path) -> None:
    subject = motions_dir / "cmu_asf_amc" / "09"
    assert parse_asf(subject / "09.asf").unit_m == pytest.approx(CMU_UNIT_M)
    beside = read_motion(subject / "09_06.amc")
    explicit = read_amc(subject / "09_06.amc", asf=subject / "09.asf")
    np.testing.assert_allclose(explicit.quats, beside.quats)
    np.testing.assert_allclose(explicit.root_pos, beside.root_pos)
