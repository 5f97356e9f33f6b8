"""The network's one inference path: features -> windows -> transfer -> stitch -> decode -> limits ->
ground (frame by frame: stance feet on the floor), and the guard's verdict on each clip.

The stages are functions so that ``ikmr convert`` can run them in its processes (``prepare_clip`` and
``finish_clips`` in the workers, ``transfer_batch`` on the model thread: pipeline/work.py and
convert.py), while ``retarget_clips`` runs the same functions in one process for ``ikmr eval``,
finetuning, the benchmark and the tests.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from functools import cache

import mujoco
import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import feature_kind
from ikmr_cli.model.ikmr import CPU_CHUNK
from ikmr_cli.pipeline.guard import GuardConfig, GuardReport, assess
from ikmr_cli.pipeline.stitch import stitch
from ikmr_cli.pipeline.windows import Batch, WindowPacker, WindowSpec, cut_windows
from ikmr_cli.robot import flight, g1
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import (
    CONTACT_BAND_M,
    clamp_to_limits,
    ground_aligned_arrays,
    grounded_body_positions,
    straight_height,
)
from ikmr_cli.robot.refine import RefineConfig, refine
from ikmr_cli.robot.refine_setup import TOE_X
from ikmr_cli.robot.temporal import smooth_clips
from ikmr_cli.teacher import contact
from ikmr_cli.teacher.contact import plant_feet, source_vertical, stance_and_heel
from ikmr_cli.teacher.scaling import KEY_NAMES, keypoint_targets

# The refinement's targets follow the scaled root's horizontal position low-passed by a Gaussian of this
# std (s): the network's root is robust to noise on the source root, and its targets must not bring the
# noise back (their height is rebuilt from the feet instead: ``contact.source_vertical``).
GOAL_ROOT_SMOOTH_S = 0.2
ANKLES = [KEY_NAMES.index("left_ankle"), KEY_NAMES.index("right_ankle")]
PELVIS = KEY_NAMES.index("pelvis")


@dataclass(frozen=True)
class ClipInput:
    """What the network, the decode and the guard need of one human clip at the model rate."""

    root: ft.HumanRoot
    xa: np.ndarray  # (T, HUMAN_DIM) features
    targets: np.ndarray  # (T, K, 3) scaled human keypoints: the teacher's targets, for the guard
    contacts: np.ndarray  # (T, 2) bool: the source's left/right foot stance (heel or toe down)
    planted: np.ndarray  # (T, 2) bool: heel down, the feet the refinement holds flat and still
    flight: np.ndarray  # (T,) bool: both source feet off the floor (no contact, nothing planted)
    goals: np.ndarray  # (T, K, 3) the refinement's targets: ``targets`` on a smooth root, ankles planted
    jittery: bool = False  # joint positions whose jitter the reader filtered (``PositionSource.smoothed_s``)

    @property
    def num_frames(self) -> int:
        return self.root.num_frames

    @property
    def toes(self) -> np.ndarray:
        """(T, 2) bool: the feet whose sole's front the refinement holds on the floor, a heel or a toe down
        (``contacts``); on jittery keypoints the planted feet only, as every sole point: the split between a
        heel and a toe down rests on the two joints' heights within 3 cm of the floor, and such keypoints
        came with centimetres of jitter."""
        return self.planted if self.jittery else self.contacts


@dataclass(frozen=True)
class Retargeted:
    """One clip's output: the grounded motion, its native-NPZ arrays (body poses, velocities) and the
    guard's report."""

    motion: RobotMotion
    arrays: dict[str, np.ndarray]
    guard: GuardReport


def inference_settings(refinement: RefineConfig | None) -> str:
    """A short key of every setting of this path besides the weights (cached outputs are keyed on it)."""
    settings = {"decode_smooth": ft.DECODE_SMOOTH_FRAMES, "anchor": [ft.ANCHOR_TAU_S, ft.ANCHOR_DAMPING],
                "goal_root_smooth": GOAL_ROOT_SMOOTH_S, "band": CONTACT_BAND_M,
                "contacts": [contact.ENTER, contact.EXIT, contact.SPEED_SMOOTH_S],
                "flight": [contact.FLIGHT_HEIGHT, contact.FLIGHT_SMOOTH_S, contact.FLIGHT_MIN_FRAMES,
                           contact.FLIGHT_RISE, contact.NOISY_ROOT_M, contact.STEADY_S, contact.NOISY_SMOOTH_S,
                           contact.NOISE_MARGIN, flight.GRAVITY, flight.FLIGHT_MAX_S],
                "refine": asdict(refinement) if refinement is not None else None,
                "soles": {"toe_x": TOE_X, "toes_on_jittery_keypoints": False},
                "height_target": {"jittery_smooth": True, "cap": "straight legs over a planted heel"}}
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]


@cache
def _g1_model() -> mujoco.MjModel:
    return g1.load_mj_model(scene=False)


def prepare_clip(motion: HumanMotion, kind: str = ft.POSITIONS) -> ClipInput:
    """Features (of the checkpoint's ``kind``), root track and guard targets of a clip at the model rate."""
    pos = canonical.joint_positions(motion)
    root, xa = ft.human_inputs(motion, kind, pos)
    root_pos = np.asarray(motion.root_pos, dtype=np.float64)
    model = _g1_model()
    # Scaled on the canonical skeleton (root.offsets): the source's own rest pose would change the leg
    # ratio with the encoding (a rig's bent rest pose shortens its pelvis-to-ankle distance).
    targets = keypoint_targets(pos, root_pos, root.offsets, motion.fps, model)
    # The refinement's view of the clip: the body about a steady root, from which its targets, the floor
    # under them and the foot contacts all come. The horizontal root is low-passed; the height is rebuilt
    # from the feet, with the source's flights on a free fall (``contact.source_vertical``): the root's
    # noise is not brought back, its vertical motion is kept. No foot of a flight frame is down.
    leg = canonical.leg_length(motion.offsets)
    airborne, height = source_vertical(pos, motion.fps, leg)
    smooth_root = gaussian_filter1d(root_pos, GOAL_ROOT_SMOOTH_S * motion.fps, axis=0, mode="nearest")
    smooth_root[:, 2] = height
    steady = pos + (smooth_root - root_pos)[:, None]
    goals = keypoint_targets(steady, smooth_root, root.offsets, motion.fps, model)
    contacts, planted = stance_and_heel(steady, motion.fps, leg)
    contacts, planted = contacts & ~airborne[:, None], planted & ~airborne[:, None]
    goals[:, ANKLES] = plant_feet(goals[:, ANKLES], motion.fps, planted)
    jittery = motion.positions is not None and motion.positions.smoothed_s > 0
    return ClipInput(root, xa, targets, contacts, planted, airborne, goals, jittery)


# Windows per network call on each device. Every call has exactly this many (the last chunk of a batch
# is padded by repeating its last window), so a window's output never depends on how many windows, or
# which, share its batch: kernels choose their blocking by the batch's size (a CPU call of 1 or 5
# windows differs from the same windows among 128 in the last bits), and a clip's output must be a
# function of the clip alone.
TRANSFER_CHUNK = {"cpu": CPU_CHUNK, "cuda": 1024}


@torch.inference_mode()
def transfer_batch(model: torch.nn.Module, batch: Batch) -> np.ndarray:
    """One packed batch of windows through the network, on the model's device and dtype, in calls of
    ``TRANSFER_CHUNK`` windows."""
    param = next(model.parameters())
    chunk = TRANSFER_CHUNK.get(param.device.type, CPU_CHUNK)
    n = batch.xa.shape[0]
    out = np.empty((n, *batch.xa.shape[1:-1], ft.ROBOT_DIM), np.float32)
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)
        xa, sa = (torch.from_numpy(_padded(a[start:stop], chunk)).to(device=param.device, dtype=param.dtype)
                  for a in (batch.xa, batch.sa))
        out[start:stop] = model.transfer(xa, sa)[: stop - start].float().cpu().numpy()
    return out


def transfer_clips(model: torch.nn.Module, clips: Sequence[tuple[np.ndarray, np.ndarray]], spec: WindowSpec,
                   batch: int) -> list[np.ndarray]:
    """Each clip's windows (cut already: ``cut_windows``) and skeleton through the network, packed across
    the clips into calls of up to ``batch`` windows (``transfer_batch``); each clip's output windows."""
    packer = WindowPacker(batch=batch, spec=spec)
    outs = [np.empty((packer.add_windows(i, wins, sa), spec.length, ft.ROBOT_DIM), np.float32)
            for i, (wins, sa) in enumerate(clips)]
    for b in packer.flush():
        yb = transfer_batch(model, b)
        for key, rows in b.parts():
            outs[key][b.index[rows]] = yb[rows]
    return outs


def _padded(a: np.ndarray, rows: int) -> np.ndarray:
    """``a`` with its last row repeated up to ``rows`` rows."""
    if a.shape[0] == rows:
        return np.ascontiguousarray(a)
    return np.concatenate([a, np.broadcast_to(a[-1:], (rows - a.shape[0], *a.shape[1:]))])


def decode_clip(windows: np.ndarray, clip: ClipInput, spec: WindowSpec, kin: G1Kinematics) -> RobotMotion:
    """A clip's output windows stitched, decoded and clamped into the joint limits (not yet grounded)."""
    robot = ft.decode_robot(stitch(windows, clip.num_frames, spec), clip.root, kin.spec)
    return clamp_to_limits(robot, kin.spec)


def finish_clips(robots: Sequence[RobotMotion], clips: Sequence[ClipInput], norm: ft.FeatureNorm,
                 kin: G1Kinematics, guard: GuardConfig = GuardConfig(),
                 refinement: RefineConfig | None = RefineConfig()) -> list[Retargeted]:
    """Refine decoded clips (``robot.refine``; None: off), ground them frame by frame (stance soles on
    the floor, the source's flights on a ballistic arc: ``robot.flight``) and judge each with the
    guard. FK and velocities run clip by clip: a batched pass over several clips' frames rounds each
    frame by where it falls in the batch (vectorised kernels end in a scalar tail), and a clip's output
    must not depend on its batch-mates.

    The guard's key-body distance judges the network's own output, grounded the same way: the
    refinement pulls key bodies toward the very keypoints the guard measures against, and would hide a
    clip the network got wrong (arms swapped: 34 cm from the keypoints unrefined, 11 cm refined). Its
    height range judges what is written (``guard.assess``)."""
    judged = None
    if refinement is not None:
        judged = [grounded_body_positions([r], kin, CONTACT_BAND_M, [c.flight])[0]
                  for r, c in zip(robots, clips, strict=True)]
        goals = [levelled_goals(c, j, r.fps, kin, refinement) for r, c, j in zip(robots, clips, judged, strict=True)]
        robots = refine(robots, goals, [c.planted for c in clips], KEY_NAMES, kin, refinement,
                        toes=[c.toes for c in clips])
    robots = [replace(r, contacts=c.contacts) for r, c in zip(robots, clips, strict=True)]
    out = []
    grounded = [ground_aligned_arrays([r], kin, contact_band=CONTACT_BAND_M, flight=[c.flight])[0]
                for r, c in zip(robots, clips, strict=True)]
    for i, ((motion, arrays), clip) in enumerate(zip(grounded, clips, strict=True)):
        body_pos = arrays["body_pos_w"] if judged is None else judged[i]
        report = assess(clip.xa, norm, body_pos, kin.body_names, clip.targets, guard, arrays["body_pos_w"])
        out.append(Retargeted(motion, arrays, report))
    return out


def levelled_goals(clip: ClipInput, body_pos: np.ndarray, fps: float, kin: G1Kinematics,
                    refinement: RefineConfig) -> np.ndarray:
    """The clip's goals with the pelvis's height at the level of the network's grounded pelvis (``body_pos``,
    T x B x 3): ``robot.flight.levelled``. The refinement keeps that height's motion
    (``RefineConfig.height_smooth``); on keypoints the reader found jittery, what its filter left is in the
    legs' height too, so there it is low-passed over ``goal_smooth`` frames as the other targets are. Where
    a heel is planted it is no higher than the robot's straight legs reach (``post.straight_height``)."""
    goals = clip.goals.copy()
    z = body_pos[:, kin.body_index(g1.KEY_BODIES["pelvis"]), 2]
    height = flight.levelled(goals[:, PELVIS, 2], z, clip.flight, fps, refinement.goal_level_s)
    if clip.jittery:
        height = smooth_clips(height, [len(height)], refinement.goal_smooth)
    # Over a planted heel the pelvis stands at most as high as straight legs hold it. The level's 3 s
    # low-pass can lift a stretch of standing between deep crouches above that, and a height row that
    # cannot be met drags the planted feet (a squat's ankles slid at 8 cm/s).
    down = clip.planted.any(axis=1) & ~clip.flight
    goals[:, PELVIS, 2] = np.where(down, np.minimum(height, straight_height(kin)), height)
    return goals


def retarget_clips(model: torch.nn.Module, card: dict, motions: Sequence[HumanMotion], kin: G1Kinematics,
                   batch: int = 1024, guard: GuardConfig = GuardConfig(),
                   refinement: RefineConfig | None = RefineConfig()) -> list[Retargeted]:
    """Every clip (at the model rate) through the whole path in this process, windows packed across clips."""
    spec = WindowSpec(int(card["window"]["length"]), int(card["window"]["overlap"]))
    kind = feature_kind(card)
    clips = [prepare_clip(m, kind) for m in motions]
    outs = transfer_clips(model, [(cut_windows(c.xa, spec), c.root.static) for c in clips], spec, batch)
    robots = [decode_clip(w, c, spec, kin) for w, c in zip(outs, clips, strict=True)]
    norm = ft.FeatureNorm.from_dict(card["normalisation"])
    return finish_clips(robots, clips, norm, kin, guard, refinement)
