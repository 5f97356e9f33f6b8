"""Offscreen MuJoCo rendering of a G1 trajectory: mp4 / gif video or a png strip of key frames.

No display is needed: the OpenGL context is EGL (software Mesa or a GPU) or OSMesa, chosen here at run
time (``MUJOCO_GL`` if it names one, else EGL, then OSMesa), so it works whatever ``mujoco`` picked at
import. The camera tracks the pelvis. The source human, when given, is drawn as orange capsules between
its SMPL joints, scaled by the teacher's leg-length ratio (the same scale the robot's root follows) and
lifted so that its lowest ankle matches the robot's lowest ankle over the clip.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np

from ikmr_cli import paths
from ikmr_cli.errors import IkmrError
from ikmr_cli.files import atomic
from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, SMPL_PARENTS, HumanMotion
from ikmr_cli.physics.sweep import motion_qpos
from ikmr_cli.robot.g1 import FOOT_BODIES, load_mj_model, spec_from_model
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.teacher.scaling import compute_scaling

BACKENDS: tuple[str, ...] = ("egl", "osmesa")
HUMAN_RGBA = np.array([1.0, 0.55, 0.1, 0.8], dtype=np.float32)
VIDEO_SUFFIXES = (".mp4", ".gif")


class RenderError(IkmrError, RuntimeError):
    """Rendering is impossible here (no OpenGL backend, no video encoder) or the output is unsupported."""


@dataclass(frozen=True)
class RenderConfig:
    """Image size, output frame rate (video), number of key frames (png strip) and the tracking camera."""

    width: int = 480
    height: int = 480
    fps: float | None = None  # video frame rate; default the trajectory's (capped at 50)
    strip_frames: int = 6
    distance: float = 3.0  # m from the pelvis
    azimuth: float = 150.0  # deg; 180 looks at the robot's front when it faces +x
    elevation: float = -15.0  # deg


def gl_context(width: int, height: int):
    """A current offscreen OpenGL context from the first backend that works; RenderError if none does."""
    wanted = os.environ.get("MUJOCO_GL", "").lower()
    errors = []
    for name in (wanted,) if wanted in BACKENDS else BACKENDS:
        try:
            ctx = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
            ctx.make_current()
            return ctx
        except Exception as exc:  # noqa: BLE001 - any failure means "try the next backend"
            errors.append(f"{name}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
    raise RenderError(
        "no offscreen OpenGL backend works (" + "; ".join(errors) + "); install EGL with software Mesa "
        "(apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6)"
    )


def human_overlay(human: HumanMotion, model: mujoco.MjModel, robot_ankle_min_z: float) -> np.ndarray:
    """(T_h, 22, 3) source joints scaled by the teacher's leg ratio, lowest ankle at the robot's."""
    joints, _ = human_fk(np.asarray(human.quats, float), np.asarray(human.root_pos, float), human.offsets)
    scaled = joints * compute_scaling(human.offsets, model).leg_ratio
    ankles = [SMPL_JOINTS.index("left_ankle"), SMPL_JOINTS.index("right_ankle")]
    scaled[..., 2] += robot_ankle_min_z - scaled[:, ankles, 2].min()
    return scaled


def _add_skeleton(scene: mujoco.MjvScene, joints: np.ndarray) -> None:
    """Append capsules (bones) and spheres (joints) of one human pose to the scene."""
    for j, p in enumerate(SMPL_PARENTS):
        if scene.ngeom + 2 > scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, 0.03), joints[j], np.eye(3).ravel(), HUMAN_RGBA
        )
        scene.ngeom += 1
        if p >= 0:
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(
                geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), HUMAN_RGBA
            )
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.015, joints[p], joints[j])
            scene.ngeom += 1


class _Offscreen:
    """A MuJoCo scene, tracking camera and offscreen buffer for one model."""

    def __init__(self, model: mujoco.MjModel, cfg: RenderConfig):
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, cfg.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, cfg.height)
        self.model, self.cfg = model, cfg
        self.gl = gl_context(cfg.width, cfg.height)
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 200)
        self.option, self.perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = model.body("pelvis").id
        self.camera.distance, self.camera.azimuth, self.camera.elevation = (
            cfg.distance,
            cfg.azimuth,
            cfg.elevation,
        )
        self.viewport = mujoco.MjrRect(0, 0, cfg.width, cfg.height)
        self.pixels = np.zeros((cfg.height, cfg.width, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData, human_joints: np.ndarray | None) -> np.ndarray:
        mujoco.mjv_updateScene(
            self.model, data, self.option, self.perturb, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        if human_joints is not None:
            _add_skeleton(self.scene, human_joints)
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        mujoco.mjr_readPixels(self.pixels, None, self.viewport, self.context)
        return np.flipud(self.pixels).copy()

    def close(self) -> None:
        self.context.free()
        self.gl.free()


def frame_indices(num_frames: int, fps: float, out_fps: float) -> np.ndarray:
    """Trajectory frames shown at each output frame time (nearest frame)."""
    duration = num_frames / fps
    times = np.arange(0.0, duration, 1.0 / out_fps)
    return np.minimum(np.round(times * fps).astype(int), num_frames - 1)


def render_frames(
    motion: RobotMotion,
    frames: np.ndarray,
    cfg: RenderConfig = RenderConfig(),
    *,
    human: HumanMotion | None = None,
    xml: str | Path | None = None,
) -> np.ndarray:
    """(N, H, W, 3) uint8 images of the given trajectory frames."""
    model = load_mj_model(xml, scene=True)
    spec = spec_from_model(model, Path(xml) if xml else paths.G1_XML)
    qpos = motion_qpos(model, spec, motion)
    data = mujoco.MjData(model)
    feet = [model.body(b).id for b in FOOT_BODIES.values()]
    overlay = None
    if human is not None:
        ankle_z = []
        for t in range(motion.num_frames):
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, data)
            ankle_z.append(data.xpos[feet, 2].min())
        overlay = human_overlay(human, model, float(min(ankle_z)))
    view = _Offscreen(model, cfg)
    try:
        images = []
        for t in frames:
            data.qpos[:] = qpos[t]
            mujoco.mj_forward(model, data)
            joints = None
            if overlay is not None:
                joints = overlay[min(int(round(t / motion.fps * human.fps)), overlay.shape[0] - 1)]
            images.append(view.render(data, joints))
        return np.stack(images)
    finally:
        view.close()


def render_trajectory(
    motion: RobotMotion,
    out: str | Path,
    cfg: RenderConfig = RenderConfig(),
    *,
    human: HumanMotion | None = None,
    xml: str | Path | None = None,
) -> Path:
    """Write ``out``: .png (a strip of ``cfg.strip_frames`` key frames side by side), .mp4 or .gif."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".png", *VIDEO_SUFFIXES):
        raise RenderError(f"{out}: unsupported output type {suffix!r} (use .png, .mp4 or .gif)")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RenderError(
            f"{out}: mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); use .gif or .png"
        )
    if suffix == ".png":
        frames = np.linspace(0, motion.num_frames - 1, max(cfg.strip_frames, 1)).round().astype(int)
        images = render_frames(motion, frames, cfg, human=human, xml=xml)
        with atomic(out, keep_suffix=True) as tmp:
            iio.imwrite(tmp, np.concatenate(list(images), axis=1))
        return out
    out_fps = cfg.fps or min(motion.fps, 50.0)
    images = render_frames(
        motion, frame_indices(motion.num_frames, motion.fps, out_fps), cfg, human=human, xml=xml
    )
    with atomic(out, keep_suffix=True) as tmp:
        if suffix == ".gif":
            iio.imwrite(tmp, images, duration=1000.0 / out_fps, loop=0)
        else:
            iio.imwrite(tmp, images, fps=out_fps, codec="libx264", plugin="FFMPEG")
    return out
