"""``ikmr render --source`` reads the human motion as convert does: a rig no built-in scheme knows
needs, and takes, ``--joint-map`` (the CMU walk with its bones renamed; skipped without ../shared or
an offscreen OpenGL backend)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from typer.testing import CliRunner

from ikmr_cli.cli import app
from ikmr_cli.io.native import write_native
from ikmr_cli.physics import render
from ikmr_cli.robot.g1 import load_mj_model
from ikmr_cli.robot.motion import RobotMotion

# The CMU cgspeed names of the walk's joints that SMPL has, and their SMPL joints.
CMU_TO_SMPL = {
    "Hips": "pelvis", "LeftUpLeg": "left_hip", "LeftLeg": "left_knee", "LeftFoot": "left_ankle",
    "LeftToeBase": "left_foot", "RightUpLeg": "right_hip", "RightLeg": "right_knee", "RightFoot": "right_ankle",
    "RightToeBase": "right_foot", "LowerBack": "spine1", "Spine": "spine2", "Spine1": "spine3", "Neck1": "neck",
    "Head": "head", "LeftShoulder": "left_collar", "LeftArm": "left_shoulder", "LeftForeArm": "left_elbow",
    "LeftHand": "left_wrist", "RightShoulder": "right_collar", "RightArm": "right_shoulder",
    "RightForeArm": "right_elbow", "RightHand": "right_wrist",
}
SIZE = 64


@pytest.fixture(scope="module", autouse=True)
def gl_backend() -> None:
    try:
        render.gl_context(8, 8).free()
    except render.RenderError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")


def _renamed_rig(src: Path, out: Path, frames: int = 60) -> dict[str, str]:
    """The BVH with every joint called ``bone<i>`` and cut to ``frames``; the renamed joints' SMPL map."""
    names: dict[str, str] = {}

    def rename(match: re.Match) -> str:
        names[match.group(2)] = f"bone{len(names):02d}"
        return f"{match.group(1)}{names[match.group(2)]}"

    head, motion = src.read_text().split("MOTION", 1)
    lines = motion.strip().splitlines()
    rate = next(line for line in lines if line.startswith("Frame Time"))
    body = lines[lines.index(rate) + 1:][:frames]
    out.write_text(re.sub(r"^(\s*(?:ROOT|JOINT) )(\S+)", rename, head, flags=re.M)
                   + f"MOTION\nFrames: {len(body)}\n{rate}\n" + "\n".join(body) + "\n")
    return {names[cmu]: smpl for cmu, smpl in CMU_TO_SMPL.items()}


def _standing(path: Path, frames: int = 30) -> Path:
    q = load_mj_model().key("home").qpos
    motion = RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)),
                         np.tile(q[7:], (frames, 1)), "home")
    return write_native(path, motion, provenance={"method": "test", "source": "home", "ikmr_version": "test", "checkpoint_sha256": "none"})


def test_render_overlays_a_custom_rig_with_its_joint_map(motions_dir: Path, tmp_path: Path) -> None:
    rig = tmp_path / "rig.bvh"
    joints = _renamed_rig(motions_dir / "cmu_bvh" / "cmu_02_01_walk.bvh", rig)
    (tmp_path / "map.json").write_text(json.dumps({"joints": joints}))
    clip = _standing(tmp_path / "clip.npz")
    size = ["--width", str(SIZE), "--height", str(SIZE), "--frames", "2"]
    runner = CliRunner()

    unknown = runner.invoke(app, ["render", str(clip), str(tmp_path / "no_map.png"), "--source", str(rig), *size])
    assert unknown.exit_code == 2 and "rig.bvh" in unknown.output and "joint" in unknown.output
    assert not (tmp_path / "no_map.png").exists()

    plain = runner.invoke(app, ["render", str(clip), str(tmp_path / "plain.png"), *size])
    mapped = runner.invoke(app, ["render", str(clip), str(tmp_path / "out.png"), "--source", str(rig),
                                 "--joint-map", str(tmp_path / "map.json"), *size])
    assert plain.exit_code == 0 and mapped.exit_code == 0, mapped.output
    with_human = iio.imread(tmp_path / "out.png").astype(int)
    assert with_human.shape == (SIZE, 2 * SIZE, 3)
    assert np.abs(with_human - iio.imread(tmp_path / "plain.png").astype(int)).mean() > 0.5  # the human is drawn
