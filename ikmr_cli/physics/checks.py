"""MuJoCo feasibility checks of a G1 trajectory: can a robot run it as it is?

``check_trajectory(motion, thresholds) -> CheckReport``. Each check has a documented default threshold
(``CheckThresholds``, one ``ikmr validate`` flag each) and reports a status, its worst value and the
frames affected as inclusive ranges. How torques and self-collision exclusions are handled: see
``physics/sweep.py`` and docs/validate.md; which foot stands (what ``foot_skating`` and
``swing_clearance`` judge): ``physics/stance.py``.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ikmr_cli import metrics
from ikmr_cli.physics.dynamics import FloorModel
from ikmr_cli.physics.stance import StanceRule, frame_ranges, stance, swings
from ikmr_cli.physics.sweep import Sweep, sweep
from ikmr_cli.robot.g1 import FOOT_BODIES, NUM_DOF, G1Spec, load_mj_model, load_spec
from ikmr_cli.robot.motion import RobotMotion

PASS, FAIL, SKIP = "pass", "fail", "skip"


@dataclass(frozen=True)
class CheckThresholds:
    """Thresholds of every check (SI units unless the name says otherwise)."""

    limit_tol: float = 1e-3  # rad beyond a joint's range before it counts as outside
    vel_scale: float = 1.0  # allowed fraction of each motor's velocity limit
    torque_scale: float = 1.0  # allowed fraction of each motor's effort limit
    self_depth: float = 0.01  # m of capsule overlap between non-adjacent bodies counted as self-collision
    ground_depth: float = 0.01  # m of any robot geom below the floor counted as penetration
    contact_band: float = 0.03  # m: a sole (or any geom) this close to the floor touches it
    contact_vz: float = 0.3  # m/s: a sole moving vertically faster than this is not in contact
    stance_speed: float = 0.3  # m/s: a touching foot whose contact point is slower starts to stand
    release_speed: float = 0.5  # m/s: a standing foot whose contact point is faster leaves stance
    min_phase_s: float = 0.1  # s: shorter stances, and shorter in-band swings between stances, do not count
    max_flight_s: float = 0.5  # s without any ground contact that is not a ballistic flight
    ballistic_tol: float = 0.5  # |a_z + g| / g of the centre of mass (window mean) up to which it is in free fall
    skate_cm_s: float = (
        5.0  # cm/s: mean sliding speed of standing feet; per-step speeds above it are listed
    )
    jump_rad: float = 0.5  # rad: a joint step between consecutive frames above this is a discontinuity
    jump_m: float = 0.2  # m: a root step between consecutive frames above this is a discontinuity
    quat_tol: float = 1e-3  # allowed | |q| - 1 | of the root quaternion
    friction: float = 0.8  # sole/floor friction coefficient of the floor forces
    residual_bw: float = 0.05  # body weights of base wrench no floor force supplies: above it a frame is infeasible
    infeasible_frac: float = 0.05  # dynamic_feasibility fails when more frames than this fraction are infeasible


@dataclass
class CheckResult:
    """One check: status, its worst value (with unit), the threshold and the frames affected."""

    name: str
    status: str
    value: float | None
    unit: str
    threshold: float
    frames: list[tuple[int, int]] = field(default_factory=list)  # inclusive frame ranges
    details: dict[str, dict] = field(default_factory=dict)  # per joint / body pair: worst value and frames
    note: str = ""


@dataclass
class CheckReport:
    """All checks of one trajectory; ``series`` holds per-frame arrays for plots (not serialised)."""

    source: str
    fps: float
    num_frames: int
    results: list[CheckResult]
    seconds: float
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    stance_share: dict[str, float] = field(default_factory=dict)  # per foot: share of frames it stands
    double_support_share: float | None = None  # share of frames both feet stand

    @property
    def passed(self) -> bool:
        return all(r.status != FAIL for r in self.results)

    def result(self, name: str) -> CheckResult:
        return next(r for r in self.results if r.name == name)

    def to_dict(self) -> dict:
        """JSON-serialisable form (frame ranges become [first, last] pairs)."""
        return {
            "source": self.source,
            "fps": self.fps,
            "num_frames": self.num_frames,
            "passed": self.passed,
            "checker_frames_per_s": metrics.throughput(self.num_frames, self.seconds)
            if self.seconds > 0
            else None,
            "stance_share": self.stance_share,
            "double_support_share": self.double_support_share,
            "checks": [asdict(r) for r in self.results],
        }

    def table(self) -> str:
        """A readable table: check, status, worst value, threshold, frames affected."""
        rows = [
            f"{self.source}  ({self.num_frames} frames at {self.fps:g} fps): {'PASS' if self.passed else 'FAIL'}"
        ]
        if self.stance_share:
            rows.append("  stance: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in self.stance_share.items())
                        + f" of frames, both {100 * self.double_support_share:.0f} %")
        rows.append(f"  {'check':<20}{'status':<8}{'worst':>12}  {'threshold':>10}  {'unit':<14}frames")
        for r in self.results:
            value = "-" if r.value is None else f"{r.value:.4g}"
            rows.append(
                f"  {r.name:<20}{r.status:<8}{value:>12}  {r.threshold:>10.4g}  {r.unit:<14}{_ranges_text(r.frames)}"
            )
            for key, d in list(r.details.items())[:8]:
                rows.append(f"      {key}: worst {d['worst']:.4g} in {_ranges_text(d['frames'])}")
            if r.note and r.status != PASS:
                rows.append(f"      {r.note}")
        return "\n".join(rows)


def _ranges_text(ranges: list[tuple[int, int]], limit: int = 6) -> str:
    text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in ranges[:limit])
    return text + (f" (+{len(ranges) - limit} more)" if len(ranges) > limit else "")


def _result(name: str, bad: np.ndarray, value: float, unit: str, threshold: float, **kw) -> CheckResult:
    return CheckResult(
        name, FAIL if bad.any() else PASS, float(value), unit, threshold, frame_ranges(bad), **kw
    )


def _per_column(names, bad: np.ndarray, value: np.ndarray) -> dict[str, dict]:
    """Details for every column (joint) with a bad frame: its worst value and frame ranges."""
    return {
        names[j]: {"worst": float(value[:, j].max()), "frames": frame_ranges(bad[:, j])}
        for j in np.flatnonzero(bad.any(axis=0))
    }


@lru_cache(maxsize=4)
def _models(xml: str | None) -> tuple[G1Spec, mujoco.MjModel, mujoco.MjModel]:
    return load_spec(xml), load_mj_model(xml, scene=True), load_mj_model(xml, scene=False)


def _finite(motion: RobotMotion) -> np.ndarray:
    """Frames whose values are all finite and whose root quaternion is not zero."""
    arrays = (motion.root_pos, motion.root_quat, motion.dof_pos)
    finite = np.all([np.isfinite(a).all(axis=1) for a in arrays], axis=0)
    return finite & (np.linalg.norm(np.nan_to_num(motion.root_quat), axis=1) > 1e-6)


def _joint_limits(motion: RobotMotion, spec: G1Spec, th: CheckThresholds) -> CheckResult:
    excess = metrics.limit_excess(motion.dof_pos, spec.lower, spec.upper)
    bad = excess > th.limit_tol
    return _result(
        "joint_limits", bad.any(1), excess.max(initial=0.0), "rad", th.limit_tol,
        details=_per_column(spec.joint_names, bad, excess),
    )  # fmt: skip


def _ratio_check(name: str, values: np.ndarray, limit: np.ndarray, scale: float, spec: G1Spec) -> CheckResult:
    ratio = np.abs(values) / limit
    bad = ratio > scale
    return _result(
        name,
        bad.any(1),
        ratio.max(initial=0.0),
        "x limit",
        scale,
        details=_per_column(spec.joint_names, bad, ratio),
    )


def _self_collision(sw: Sweep, num_frames: int, th: CheckThresholds) -> CheckResult:
    by_pair: dict[str, dict[int, float]] = defaultdict(dict)
    for c in sw.self_contacts:
        if c.depth > th.self_depth:
            frames = by_pair[f"{c.body1}/{c.body2}"]
            frames[c.frame] = max(frames.get(c.frame, 0.0), c.depth)
    bad = np.zeros(num_frames, bool)
    details = {}
    for pair, frames in by_pair.items():
        mask = np.zeros(num_frames, bool)
        mask[list(frames)] = True
        bad |= mask
        details[pair] = {"worst": max(frames.values()), "frames": frame_ranges(mask)}
    worst = max((d["worst"] for d in details.values()), default=0.0)
    return _result("self_collision", bad, worst, "m", th.self_depth, details=details)


def _ground(sw: Sweep, th: CheckThresholds) -> CheckResult:
    depth = np.maximum(-sw.floor_dist, 0.0)
    bad = depth > th.ground_depth
    worst = int(np.argmax(depth))
    note = f"deepest: {sw.floor_body[worst]} at frame {worst}" if depth[worst] > 0 else ""
    return _result("ground_penetration", bad, depth.max(), "m", th.ground_depth, note=note)


GRAVITY = 9.81  # m/s^2
BALLISTIC_WINDOW_S = 0.2  # s: the free-fall error is averaged over this window within a run off the floor


def free_fall_error(com_z: np.ndarray, airborne: np.ndarray, fps: float) -> np.ndarray:
    """(T,) |a_z + g| / g of the centre of mass (second central differences) at the airborne frames whose
    both neighbours are airborne too (the difference then spans no take-off or landing); NaN elsewhere.
    0 in free fall, 1 for a body held at a constant height in the air."""
    err = np.full(len(com_z), np.nan)
    if len(com_z) < 3:
        return err
    inner = airborne[:-2] & airborne[1:-1] & airborne[2:]
    acc = (com_z[2:] - 2.0 * com_z[1:-1] + com_z[:-2]) * fps * fps
    err[1:-1] = np.where(inner, np.abs(acc + GRAVITY) / GRAVITY, np.nan)
    return err


def ballistic(com_z: np.ndarray, airborne: np.ndarray, fps: float, tol: float) -> np.ndarray:
    """(T,) bool: airborne frames on a free fall. Within each airborne run, a frame's ``free_fall_error`` is
    averaged over the run's frames within ``BALLISTIC_WINDOW_S`` of it (single frames of a real jump read up
    to 0.6 g, a flight's mean under 0.25 g); the frame is ballistic when that mean is at most ``tol``."""
    err = free_fall_error(com_z, airborne, fps)
    half = max(int(round(BALLISTIC_WINDOW_S * fps / 2)), 1)
    kernel = np.ones(2 * half + 1)
    out = np.zeros(len(com_z), bool)
    for a, b in frame_ranges(airborne):
        e = err[a : b + 1]
        known = np.isfinite(e)
        total = np.convolve(np.where(known, e, 0.0), kernel, mode="same")
        count = np.convolve(known.astype(float), kernel, mode="same")
        out[a : b + 1] = (count > 0) & (total <= tol * np.maximum(count, 1.0))
    return out


def _floating(sw: Sweep, fps: float, th: CheckThresholds) -> CheckResult:
    """Runs of frames with no geom within the contact band of the floor whose frames off a free fall last
    longer than ``max_flight_s``: a jump's flight follows a ballistic arc and is not floating."""
    off = ~sw.support
    runs = [(a, b) for a, b in frame_ranges(off) if (b - a + 1) / fps > th.max_flight_s]
    held = off.copy()
    if runs:  # free falls only matter where a run is long enough
        held &= ~ballistic(sw.com_height, off, fps, th.ballistic_tol)
    longest = max((held[a : b + 1].sum() / fps for a, b in frame_ranges(off)), default=0.0)
    bad = np.zeros(off.shape[0], bool)
    for a, b in runs:
        if held[a : b + 1].sum() / fps > th.max_flight_s:
            bad[a : b + 1] = held[a : b + 1]
    flights = sum(1 for a, b in runs if not bad[a : b + 1].any())
    note = f"{flights} run(s) off the floor longer than {th.max_flight_s:g} s on a ballistic arc, not counted"
    return _result("floating", bad, longest, "s", th.max_flight_s, note=note if flights else "")


def stance_rule(th: CheckThresholds) -> StanceRule:
    return StanceRule(band=th.contact_band, enter_speed=th.stance_speed, stay_speed=th.release_speed,
                      min_phase_s=th.min_phase_s)


def _skating(sw: Sweep, standing: np.ndarray, fps: float, th: CheckThresholds) -> CheckResult:
    mean = metrics.foot_skating(sw.contact_track, standing, fps)
    speed = metrics.foot_sliding_speed(sw.contact_track, standing, fps) * 100.0  # (T-1, 2) cm/s
    fast = np.zeros(standing.shape[0], bool)
    fast[1:] = (speed > th.skate_cm_s).any(axis=1)
    status = FAIL if mean > th.skate_cm_s else PASS
    note = f"worst step {speed.max(initial=0.0):.1f} cm/s; frames list steps above the threshold"
    return CheckResult(
        "foot_skating", status, mean, "cm/s (mean)", th.skate_cm_s, frame_ranges(fast), note=note
    )


def _swing_clearance(sw: Sweep, standing: np.ndarray, fps: float, th: CheckThresholds) -> CheckResult:
    """Swing phases whose sole never rises above the contact band; the value is the lowest swing peak."""
    phases = swings(standing, sw.sole_height, fps, stance_rule(th))
    dragged = [p for p in phases if p.peak <= th.contact_band]
    bad = np.zeros(standing.shape[0], bool)
    details: dict[str, dict] = {}
    for k, side in enumerate(FOOT_BODIES):
        mask = np.zeros(standing.shape[0], bool)
        for p in (p for p in dragged if p.foot == k):
            mask[p.first : p.last + 1] = True
        if mask.any():
            details[f"{side} foot"] = {"worst": min(p.peak for p in dragged if p.foot == k),
                                       "frames": frame_ranges(mask)}
        bad |= mask
    return CheckResult(
        "swing_clearance", FAIL if dragged else PASS, min((p.peak for p in phases), default=None), "m (peak)",
        th.contact_band, frame_ranges(bad), details=details,
        note=f"{len(dragged)} of {len(phases)} swings keep the sole inside the {100 * th.contact_band:g} cm band",
    )


def _dynamic_feasibility(sw: Sweep, th: CheckThresholds) -> CheckResult:
    bad = sw.residual_bw > th.residual_bw
    frac = float(bad.mean()) if bad.size else 0.0
    return CheckResult(
        "dynamic_feasibility", FAIL if frac > th.infeasible_frac else PASS, float(sw.residual_bw.mean()),
        "BW (mean)", th.residual_bw, frame_ranges(bad),
        note=f"{100 * frac:.1f} % of frames need more than {th.residual_bw:g} BW the floor cannot give "
             f"(fails above {100 * th.infeasible_frac:g} %); worst {sw.residual_bw.max(initial=0.0):.3g} BW",
    )  # fmt: skip


def _quaternion(motion: RobotMotion, th: CheckThresholds) -> CheckResult:
    err = np.abs(np.linalg.norm(motion.root_quat, axis=1) - 1.0)
    return _result("root_quaternion", err > th.quat_tol, err.max(initial=0.0), "|norm-1|", th.quat_tol)


def _discontinuity(motion: RobotMotion, spec: G1Spec, th: CheckThresholds) -> CheckResult:
    T = motion.num_frames
    joint_step = np.zeros((T, NUM_DOF))
    joint_step[1:] = np.abs(np.diff(motion.dof_pos, axis=0))
    root_step, rot_step = np.zeros(T), np.zeros(T)
    if T > 1:
        root_step[1:] = np.linalg.norm(np.diff(motion.root_pos, axis=0), axis=1)
        rot = Rotation.from_quat(motion.root_quat, scalar_first=True)
        rot_step[1:] = (rot[:-1].inv() * rot[1:]).magnitude()
    steps = np.concatenate([joint_step, rot_step[:, None], root_step[:, None]], axis=1)
    limits = np.concatenate([np.full(NUM_DOF + 1, th.jump_rad), [th.jump_m]])  # joints, root rotation
    bad = steps > limits
    names = (*spec.joint_names, "root_rotation", "root_position")
    return _result(
        "discontinuity", bad.any(1), steps[:, :NUM_DOF + 1].max(initial=0.0), "rad/frame", th.jump_rad,
        details=_per_column(names, bad, steps), note=f"root position threshold {th.jump_m} m/frame",
    )  # fmt: skip


def check_trajectory(
    motion: RobotMotion, thresholds: CheckThresholds = CheckThresholds(), *, xml: str | Path | None = None
) -> CheckReport:
    """Run every check on a trajectory (``xml``: another G1 MJCF with the same joints, default the project's)."""
    start = time.perf_counter()
    th = thresholds
    spec, collision_model, dynamics_model = _models(None if xml is None else str(xml))
    finite = _finite(motion)
    results = [_result("finite", ~finite, float((~finite).sum()), "frames", 0.0)]
    names = ("root_quaternion", "discontinuity", "joint_limits", "joint_velocity", "joint_torque",
             "self_collision", "ground_penetration", "floating", "foot_skating", "swing_clearance",
             "dynamic_feasibility")  # fmt: skip
    series: dict[str, np.ndarray] = {}
    shares: dict[str, float] = {}
    double = None
    if not finite.all():
        results += [CheckResult(n, SKIP, None, "", 0.0, note="not run: non-finite values") for n in names]
    else:
        sw = sweep(
            motion,
            spec,
            collision_model,
            dynamics_model,
            contact_band=th.contact_band,
            contact_vz=th.contact_vz,
            floor=FloorModel(friction=th.friction),
        )
        standing = stance(sw.feet_down, sw.contact_track, motion.fps, stance_rule(th))
        shares = {side: float(standing[:, k].mean()) for k, side in enumerate(FOOT_BODIES)}
        double = float(standing.all(axis=1).mean())
        results += [
            _quaternion(motion, th),
            _discontinuity(motion, spec, th),
            _joint_limits(motion, spec, th),
            _ratio_check("joint_velocity", sw.dof_vel, spec.vel_limit, th.vel_scale, spec),
            _ratio_check("joint_torque", sw.torque, spec.effort_limit, th.torque_scale, spec),
            _self_collision(sw, motion.num_frames, th),
            _ground(sw, th),
            _floating(sw, motion.fps, th),
            _skating(sw, standing, motion.fps, th),
            _swing_clearance(sw, standing, motion.fps, th),
            _dynamic_feasibility(sw, th),
        ]
        series = {
            "torque": sw.torque,
            "dof_vel": sw.dof_vel,
            "floor_dist": sw.floor_dist,
            "feet_down": sw.feet_down,
            "standing": standing,
            "sole_height": sw.sole_height,
            "com_height": sw.com_height,
            "residual_bw": sw.residual_bw,
        }
    return CheckReport(
        motion.source, float(motion.fps), motion.num_frames, results, time.perf_counter() - start, series,
        shares, double,
    )
