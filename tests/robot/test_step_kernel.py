"""The step kernel's vector lanes: each lane computes what the scalar float64 operations give, and a frame's
step is the same bytes whichever frames share its lanes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numba import njit

from ikmr_cli.robot import g1, lanes, refine, step_kernel
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import body_poses

KIN64 = G1Kinematics(dtype=torch.float64)
NAMES = tuple(g1.KEY_BODIES)
L = lanes.LANES


@njit
def _apply(a: np.ndarray, b: np.ndarray, out: np.ndarray, flags: np.ndarray) -> None:
    """Every lane operation on the rows of ``a`` and ``b`` (R, L) into ``out`` (10, R, L), and the tests
    (R, 2)."""
    for r in range(a.shape[0]):
        x, y = lanes.load(a, r), lanes.load(b, r)
        results = (lanes.add(x, y), lanes.sub(x, y), lanes.mul(x, y), lanes.div(x, y), lanes.sqrt(x),
                   lanes.maximum(x, y), lanes.minimum(x, y), lanes.where_less(x, y, x, y), lanes.neg(x),
                   lanes.splat(a[r, 0]))
        for k in range(10):
            lanes.store(out, (k, r), results[k])
        flags[r, 0], flags[r, 1] = lanes.nonzero(x), lanes.any_le(x, y)


def test_lane_operations_are_the_scalar_float64_ones_to_the_bit() -> None:
    rng = np.random.default_rng(0)
    special = np.array([0.0, -0.0, 1e-310, -1e-310, np.inf, -np.inf, np.nan, 1.0, -2.5, 1e300])
    a = np.where(rng.random((400, L)) < 0.2, rng.choice(special, (400, L)), rng.normal(size=(400, L)))
    b = np.where(rng.random((400, L)) < 0.2, rng.choice(special, (400, L)), rng.normal(size=(400, L)))
    a[:50] = 0.0  # rows zero in every lane (some of them -0)
    a[:25, ::2] = -0.0
    out, flags = np.empty((10, 400, L)), np.empty((400, 2), dtype=np.bool_)
    with np.errstate(all="ignore"):
        _apply(a, b, out, flags)
        want = (a + b, a - b, a * b, a / b, np.sqrt(a), np.where(b > a, b, a), np.where(b < a, b, a),
                np.where(a < b, a, b), -a, np.repeat(a[:, :1], L, axis=1))
    for got, expected in zip(out, want, strict=True):
        assert got.tobytes() == expected.tobytes()
    assert (flags[:, 0] == (a != 0).any(1)).all() and (flags[:, 1] == (a <= b).any(1)).all()


def _problem(frames: int, seed: int) -> tuple[RobotMotion, np.ndarray, np.ndarray]:
    """A home pose swinging its joints, key targets 3 cm off and alternating stance (every term acts)."""
    rng = np.random.default_rng(seed)
    q = g1.load_mj_model().key("home").qpos
    t = np.arange(frames)[:, None] / 30.0
    swing = 0.3 * np.sin(2.0 * np.pi * rng.uniform(0.3, 1.2, 29) * t + rng.uniform(0, 6.3, 29))
    dof = np.clip(q[7:] + swing, KIN64.spec.lower, KIN64.spec.upper)
    motion = RobotMotion(30.0, np.tile(q[:3], (frames, 1)), np.tile(q[3:7], (frames, 1)), dof)
    keys = body_poses(motion, KIN64)[0][:, [KIN64.body_index(g1.KEY_BODIES[k]) for k in NAMES]] + 0.03
    stance = np.ones((frames, 2), bool)
    stance[(np.arange(frames) // 10) % 4 == 1, 0] = False
    stance[(np.arange(frames) // 10) % 4 == 3, 1] = False
    return motion, keys, stance


def test_a_frames_step_is_the_same_bytes_whichever_frames_share_its_lanes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel's arguments from a refinement, solved on all frames, in reverse, and in groups that leave
    a frame with other companions (and a short last group): the same rows."""
    calls = []
    steps = step_kernel.steps

    def record(*args):
        calls.append(args)
        return steps(*args)
    monkeypatch.setattr(step_kernel, "steps", record)
    motion, keys, stance = _problem(43, 0)
    cfg = refine.RefineConfig(coarse_stride=1)
    refine.refine([motion], [keys], [stance], NAMES, KIN64, cfg, compiled=True)
    assert calls
    for args in calls:
        frames = args[0]
        want, want_deep = steps(*args)
        assert np.isfinite(want).all() and np.isfinite(want_deep).any()
        orders = [frames[::-1], *(np.r_[frames[s:], frames[:s]] for s in (1, 3, L + 5))]
        for order in orders:
            got, deep = steps(order, *args[1:])
            index = {f: i for i, f in enumerate(frames)}
            rows = [index[f] for f in order]
            assert got.tobytes() == want[rows].tobytes() and deep.tobytes() == want_deep[rows].tobytes()
        one, deep = steps(frames[5:6], *args[1:])
        assert one.tobytes() == want[5:6].tobytes() and deep.tobytes() == want_deep[5:6].tobytes()
