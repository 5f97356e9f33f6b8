"""The body's vertical motion in an output against the scaled source and the teacher: does a run still
rise, does a jump still leave the floor, and is a flight ballistic? ``ikmr eval`` and
scripts/vertical_report.py (docs/evaluation/vertical.md) both measure through this module.

Per clip:

- pelvis height range: the 1st to 99th percentile of the pelvis height (``pipeline.guard.height_range``,
  the guard's own range: one glitch frame does not set it, while a 0.6 s flight's apex spans far more
  than 1 % of a clip's frames), of the output and of the scaled source, and their ratio. The scaled
  source's height is the one its standing legs give (``SourceTrack.height``): in stance the pelvis with
  its lowest foot part on the floor (``teacher.contact.source_vertical``, the refinement's goal), over a
  flight the source's own arc above the ground from take-off to landing, times the leg ratio. A robot
  on a flat floor stands on its soles, so its pelvis height is its legs' height too. The ratio over the
  teacher's pelvis target (the pelvis above the source's floor line, ``teacher.scaling.source_floor``)
  is kept beside it (``floor_range_ratio``): where the source's whole body rises and falls with its
  feet (a rig that holds the root still and moves the feet, a floor that is not flat) that range counts
  motion which no body standing on a flat floor makes;
- flight frames: no foot within ``FLIGHT_CLEARANCE_M`` of the floor, a foot's height being its lowest
  sole point (the collision capsules), from MuJoCo kinematics (``CheckReport.series["sole_height"]``, the
  heights every contact check reads); the source's flights are the ones the converter finds
  (``teacher.contact.source_vertical``, ``ClipInput.flight``);
- the per-frame pelvis height error against the teacher's output (95th percentile);
- the ballistic residual over the flight frames: in flight nothing but gravity acts on the robot, so its
  centre of mass must fall at g. The residual is the mean free-fall error |a_z + g| / g of the whole-body
  centre of mass (``physics.checks.free_fall_error``: MuJoCo's subtree centre of mass from the checks'
  inverse dynamics pass, ``CheckReport.series["com_height"]``; second central
  differences) over the flight frames whose neighbours are flight frames too (the difference then spans
  no take-off or landing): 0 for a free fall, 1 for a body held at a constant height in the air. It is
  the vertical part of the base-wrench residual (``physics.dynamics``) on those frames, without the
  moments, and it does not depend on whether a foot 2-3 cm up is given floor forces. The source's is
  that of its scaled pelvis over its own flights;
- key bodies: mean distance (cm) to the teacher's key bodies, in the world and in the pelvis frame (each
  body's offset from its own pelvis, turned into the pelvis's axes: the pose without the root).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.physics.checks import free_fall_error
from ikmr_cli.pipeline.guard import height_range
from ikmr_cli.pipeline.infer import prepare_clip
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.flight import contact_runs
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses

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


@dataclass(frozen=True)
class SourceTrack:
    """A clip's scaled source pelvis height (T,) m as its standing legs give it (the module docstring),
    the same above its floor line (T,) m (the teacher's pelvis target) and its flights (T,) bool."""

    height: np.ndarray
    floor_height: np.ndarray
    flight: np.ndarray


def standing_height(floor_z: np.ndarray, legs_z: np.ndarray, flight: np.ndarray) -> np.ndarray:
    """``SourceTrack.height`` (T,): ``legs_z`` (the goals' pelvis height, T) outside the flights; in a
    flight the pelvis above the floor line (``floor_z``, T) moved by the two heights' difference
    interpolated from the take-off frame to the landing frame (the goals' free fall is not the source's
    arc)."""
    z = np.array(legs_z, dtype=np.float64)
    gap = z - floor_z
    last = len(z) - 1
    for start, stop in contact_runs(flight):
        a, b = max(start - 1, 0), min(stop, last)
        z[start:stop] = floor_z[start:stop] + np.interp(np.arange(start, stop), [a, b], gap[[a, b]])
    return z


def vertical_measures(out: RobotMotion, series: dict[str, np.ndarray], source: SourceTrack,
                      teacher: RobotMotion | None) -> dict:
    """The per-clip figures of the module docstring from the output's check series
    (``CheckReport.series``: sole and centre of mass heights; ``teacher`` None: the output is the
    teacher's; no height error then)."""
    z = out.root_pos[:, 2]
    flight = flight_frames(series["sole_height"])
    residual, frames = ballistic_residual(series["com_height"], flight, out.fps) if flight.any() else (None, 0)
    rng, src_range, floor_range = height_range(z), height_range(source.height), height_range(source.floor_height)
    record = {
        "pelvis_range_m": rng,
        "source_pelvis_range_m": src_range,
        "pelvis_range_ratio": rng / src_range if src_range > 0 else None,
        "floor_range_ratio": rng / floor_range if floor_range > 0 else None,
        "flight_frames": int(flight.sum()),
        "ballistic_residual_g": residual,
        "ballistic_frames": frames,
    }
    if teacher is not None:
        record["pelvis_height_err_p95_cm"] = 100.0 * float(np.percentile(np.abs(z - teacher.root_pos[:, 2]), 95))
    return record


def source_track(motion: HumanMotion) -> SourceTrack:
    """The scaled source's pelvis heights and flights of a clip, as the converter reads them
    (``pipeline.infer.prepare_clip``: the goals' and the teacher's pelvis targets, ``ClipInput.flight``)."""
    clip = prepare_clip(motion)
    floor_z = clip.targets[:, 0, 2]
    return SourceTrack(standing_height(floor_z, clip.goals[:, 0, 2], clip.flight), floor_z, clip.flight)


def source_measures(source: SourceTrack, fps: float) -> dict:
    """The scaled source's own figures: pelvis height range (``SourceTrack.height``), flight frames and the
    ballistic residual of its scaled pelvis over its flights."""
    residual, frames = ballistic_residual(source.height, source.flight, fps)
    return {"pelvis_range_m": height_range(source.height), "flight_frames": int(source.flight.sum()),
            "ballistic_residual_g": residual, "ballistic_frames": frames}


def source_tracks(motions: list[HumanMotion]) -> list[SourceTrack]:
    """``source_track`` of each clip."""
    return [source_track(m) for m in motions]


def _key_bodies(motion: RobotMotion, kin: G1Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """(T, K, 3) key-body positions in the world and in the pelvis frame."""
    pos, quat = body_poses(motion, kin)
    world = pos[:, [kin.body_index(b) for b in kin.spec.key_bodies.values()]]
    inv = Rotation.from_quat(quat[:, 0], scalar_first=True).inv()
    local = np.stack([inv.apply(world[:, k] - pos[:, 0]) for k in range(world.shape[1])], axis=1)
    return world, local


def key_body_distances(out: RobotMotion, teacher: RobotMotion, kin: G1Kinematics) -> dict:
    """Mean distance (cm) of the output's key bodies to the teacher's, in the world and in the pelvis frame."""
    (world, local), (t_world, t_local) = _key_bodies(out, kin), _key_bodies(teacher, kin)
    return {"key_body_world_cm": metrics.key_body_error(world, t_world).mean_cm,
            "key_body_pelvis_cm": metrics.key_body_error(local, t_local).mean_cm}
