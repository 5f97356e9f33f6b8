"""The body's vertical motion in an output against the scaled source and the teacher: does a run still
rise, does a jump still leave the floor, and is a flight ballistic?

Per clip:

- pelvis height range (``pipeline.guard.height_range``: 1st to 99th percentile) of the output and of the
  scaled source (the teacher's pelvis target: the human pelvis times the leg ratio, raised so that a
  standing foot has the G1's ankle height), and their ratio;
- flight frames: no foot geom (the lowest sole point of either foot) within ``FLIGHT_CLEARANCE_M`` of
  the floor, from MuJoCo kinematics (``CheckReport.series["sole_height"]``);
- the per-frame pelvis height error against the teacher's output (95th percentile);
- the ballistic residual over the flight frames: in flight nothing but gravity acts on the robot, so its
  centre of mass must fall at g. The residual is |a_z + g| / g of the whole-body centre of mass (MuJoCo's
  subtree centre of mass, second central differences), over the flight frames whose neighbours are
  flight frames too (the difference then spans no take-off or landing): 0 for a free fall, 1 for a body
  held at a constant height in the air. It is the vertical part of the base-wrench residual
  (``physics.dynamics``) on those frames, without the moments, and it does not depend on whether a foot
  2-3 cm up is given floor forces.
"""

from __future__ import annotations

import numpy as np

from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.physics.checks import com_height, free_fall_error
from ikmr_cli.pipeline.guard import height_range
from ikmr_cli.pipeline.infer import prepare_clip
from ikmr_cli.robot.motion import RobotMotion

FLIGHT_CLEARANCE_M = 0.02  # m: a frame with no sole point this close to the floor is in flight


def flight_frames(sole_height: np.ndarray) -> np.ndarray:
    """(T,) bool: frames whose feet's lowest sole points (T, 2) are all above ``FLIGHT_CLEARANCE_M``."""
    return np.asarray(sole_height).min(axis=1) > FLIGHT_CLEARANCE_M


def ballistic_residual(com_z: np.ndarray, flight: np.ndarray, fps: float) -> tuple[float | None, int]:
    """Mean free-fall error |a_z + g| / g (``physics.checks.free_fall_error``) of the centre of mass over
    the flight frames whose both neighbours are flight frames (None when there are none), and how many
    frames that is."""
    err = free_fall_error(np.asarray(com_z, float), np.asarray(flight, bool), fps)
    inner = np.isfinite(err)
    return (float(err[inner].mean()), int(inner.sum())) if inner.any() else (None, 0)


def vertical_measures(out: RobotMotion, sole_height: np.ndarray, source_z: np.ndarray,
                      teacher: RobotMotion | None) -> dict:
    """The per-clip figures of the module docstring (``teacher`` None: the output is the teacher's; no
    height error then)."""
    z = out.root_pos[:, 2]
    flight = flight_frames(sole_height)
    residual, frames = ballistic_residual(com_height(out), flight, out.fps) if flight.any() else (None, 0)
    src_range = height_range(source_z)
    record = {
        "pelvis_range_m": height_range(z),
        "source_pelvis_range_m": src_range,
        "pelvis_range_ratio": height_range(z) / src_range if src_range > 0 else None,
        "flight_frames": int(flight.sum()),
        "ballistic_residual_g": residual,
        "ballistic_frames": frames,
    }
    if teacher is not None:
        record["pelvis_height_err_p95_cm"] = 100.0 * float(np.percentile(np.abs(z - teacher.root_pos[:, 2]), 95))
    return record


def source_pelvis_heights(motions: list[HumanMotion]) -> list[np.ndarray]:
    """(T,) scaled source pelvis height of each clip: the pelvis keypoint of the targets the guard and the
    teacher use (``pipeline.infer.prepare_clip``)."""
    return [prepare_clip(m).targets[:, 0, 2] for m in motions]
