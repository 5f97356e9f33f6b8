"""Offscreen rendering: a png strip, a gif, the human overlay (skipped where no OpenGL backend works)."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from ikmr_cli.physics import render
from ikmr_cli.robot.g1 import DOF_ORDER, load_mj_model
from ikmr_cli.robot.motion import RobotMotion

SIZE = 64


@pytest.fixture(scope="module", autouse=True)
def gl_backend():
    try:
        render.gl_context(8, 8).free()
    except render.RenderError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")


def arm_raise(frames: int = 12) -> RobotMotion:
    """Home pose, left arm swinging from down to forward-up."""
    q = load_mj_model().key("home").qpos
    dof = np.tile(q[7:], (frames, 1))
    dof[:, DOF_ORDER.index("left_shoulder_pitch_joint")] = np.linspace(0.2, -2.0, frames)
    return RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), dof, "arm_raise")


def test_png_strip_shows_the_motion(tmp_path):
    out = render.render_trajectory(
        arm_raise(), tmp_path / "strip.png", render.RenderConfig(width=SIZE, height=SIZE, strip_frames=3)
    )
    image = iio.imread(out)
    assert image.shape == (SIZE, 3 * SIZE, 3)
    first, last = image[:, :SIZE].astype(int), image[:, 2 * SIZE :].astype(int)
    assert image.std() > 5  # not a blank frame
    assert np.abs(first - last).mean() > 0.5  # the arm moved between the first and last key frame
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_gif_has_one_frame_per_output_time(tmp_path):
    out = render.render_trajectory(
        arm_raise(12), tmp_path / "clip.gif", render.RenderConfig(width=SIZE, height=SIZE, fps=15.0)
    )
    assert iio.imread(out, index=None).shape[0] == len(render.frame_indices(12, 30.0, 15.0)) == 6


def test_human_overlay_is_drawn(tmp_path):
    from ikmr_cli.human.motion import NUM_JOINTS, SMPL_REST_TO_WORLD, HumanMotion
    from ikmr_cli.human.skeleton import rest_offsets

    motion = arm_raise(4)
    quats = np.zeros((4, NUM_JOINTS, 4))
    quats[..., 0] = 1.0
    quats[:, 0] = SMPL_REST_TO_WORLD.as_quat(scalar_first=True)
    human = HumanMotion(30.0, np.tile([0.0, 0.6, 0.95], (4, 1)), quats, rest_offsets())
    cfg = render.RenderConfig(width=SIZE, height=SIZE)
    plain = render.render_frames(motion, np.array([0]), cfg)
    overlaid = render.render_frames(motion, np.array([0]), cfg, human=human)
    orange = (overlaid[..., 0].astype(int) - overlaid[..., 2]) > 60
    assert orange.sum() > 20 and orange.sum() > 5 * ((plain[..., 0].astype(int) - plain[..., 2]) > 60).sum()


def test_unsupported_output_is_a_clear_error(tmp_path):
    with pytest.raises(render.RenderError, match="unsupported output type"):
        render.render_trajectory(arm_raise(2), tmp_path / "x.avi")
