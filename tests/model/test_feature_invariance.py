"""Human features are a function of the motion, not of how a source encodes it (``features_from_positions``).

The same motion re-encoded exactly (other rest pose / bone axes / twists, another place and heading)
must give the same features to float32 round-off: bound 1e-5 (measured ~1e-15 in float64 before the
float32 cast, i.e. 0 after it). The real-data test compares files made independently from the same
CMU capture and is bounded by what was measured on them.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human import canonical
from ikmr_cli.human.motion import NUM_JOINTS, SMPL_PARENTS, SMPL_REST_TO_WORLD, HumanMotion
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.readers import read_motion
from ikmr_cli.model import features as ft

T = 90
EXACT = 1e-5  # exact re-encodings: float32 round-off only
PARENTS = np.asarray(SMPL_PARENTS)
# Each joint's main child, the bone a BVH-style rig lays along its local x (leaves: none).
MAIN_CHILD = {0: 3, 9: 12} | {p: j for j, p in reversed(list(enumerate(SMPL_PARENTS))) if p > 0 and p != 9}


def _mats(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(*q.shape[:-1], 3, 3)


def _quats(r: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(*r.shape[:-2], 4)


def _walk(seed: int = 0) -> HumanMotion:
    """A turning (heading across +-pi), bobbing, tilting clip with smooth motion on every joint, on a
    non-mean body (the female mean skeleton scaled by 1.07)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / ft.MODEL_FPS
    yaw = 0.6 * np.sin(0.7 * t) + 3.0
    root = np.stack([np.cumsum(np.cos(yaw)) / 30, np.cumsum(np.sin(yaw)) / 30, 0.92 + 0.03 * np.sin(5 * t)], 1)
    tilt = Rotation.from_euler("xy", np.stack([0.15 * np.sin(2 * t), 0.1 * np.cos(3 * t)], 1))
    amp, freq, phase = rng.uniform(0.1, 0.6, (21, 3)), rng.uniform(0.5, 3.0, (21, 3)), rng.uniform(0, 6, (21, 3))
    rotvec = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    quats = np.empty((T, NUM_JOINTS, 4))
    quats[:, 1:] = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat(scalar_first=True).reshape(T, 21, 4)
    quats[:, 0] = (Rotation.from_euler("z", yaw[:, None]) * tilt * SMPL_REST_TO_WORLD).as_quat(scalar_first=True)
    return HumanMotion(fps=ft.MODEL_FPS, root_pos=root, quats=quats, offsets=1.07 * rest_offsets("female"))


def _same_motion(a: HumanMotion, b: HumanMotion) -> None:
    """Positions agree to 1e-9 m (measured ~1e-15), then features to EXACT."""
    np.testing.assert_allclose(canonical.joint_positions(b), canonical.joint_positions(a), atol=1e-9)
    np.testing.assert_allclose(ft.human_features(b), ft.human_features(a), atol=EXACT)


def test_random_rest_pose_and_twists_change_nothing(reexpress):
    m = _walk()
    changed = reexpress(m, Rotation.random(NUM_JOINTS, random_state=5).as_matrix())
    assert np.abs(changed.offsets - m.offsets).max() > 0.05 and np.abs(changed.quats - m.quats).max() > 0.5
    _same_motion(m, changed)


def test_a_rig_with_bones_along_local_x_changes_nothing(reexpress):
    """BVH-style: each joint's frame has its main child's bone on +x (random twist about it)."""
    m = _walk(1)
    rng = np.random.default_rng(6)
    c = Rotation.random(NUM_JOINTS, random_state=7).as_matrix()
    for j, child in MAIN_CHILD.items():
        d = m.offsets[child] / np.linalg.norm(m.offsets[child])
        align, _ = Rotation.align_vectors(d[None], [[1.0, 0.0, 0.0]])  # align @ x = d
        c[j] = (align * Rotation.from_rotvec([rng.uniform(-np.pi, np.pi), 0.0, 0.0])).as_matrix()
    rig = reexpress(m, c)
    for child in MAIN_CHILD.values():
        np.testing.assert_allclose(rig.offsets[child], [np.linalg.norm(m.offsets[child]), 0.0, 0.0], atol=1e-9)
    _same_motion(m, rig)


def test_another_place_and_heading_changes_nothing():
    """Turned about world z, moved 3 m / -7 m and lifted 0.3 m: height is above the source floor, the
    rest is in the heading frame (measured: 6e-16)."""
    m = _walk(2)
    rz = Rotation.from_euler("z", 2.1).as_matrix()
    r = _mats(np.asarray(m.quats, dtype=np.float64))
    r[:, 0] = rz @ r[:, 0]
    moved = HumanMotion(fps=m.fps, root_pos=m.root_pos @ rz.T + [3.0, -7.0, 0.3], quats=_quats(r), offsets=m.offsets)
    np.testing.assert_allclose(canonical.joint_positions(moved), canonical.joint_positions(m) @ rz.T + [3.0, -7.0, 0.3],
                               atol=1e-9)
    np.testing.assert_allclose(ft.human_features(moved), ft.human_features(m), atol=1e-4)


def _in_centimetres(m: HumanMotion) -> HumanMotion:
    return HumanMotion(fps=m.fps, root_pos=100.0 * m.root_pos, quats=m.quats, offsets=100.0 * m.offsets)


def test_centimetres_change_nothing_but_the_height():
    """Every channel but the height is divided by the leg length (measured: 3e-16)."""
    m = _walk(3)
    keep = np.arange(ft.HUMAN_DIM) != ft.H_HEIGHT
    np.testing.assert_allclose(ft.human_features(_in_centimetres(m))[:, keep], ft.human_features(m)[:, keep], atol=1e-4)


def test_centimetres_keep_the_floor_relative_height():
    m = _walk(3)
    np.testing.assert_allclose(ft.human_features(_in_centimetres(m))[:, ft.H_HEIGHT],
                               ft.human_features(m)[:, ft.H_HEIGHT], atol=1e-4)


def _mirror_features(x: np.ndarray) -> np.ndarray:
    """What mirroring through the world x-z plane does to the features: joints swap with their
    counterparts; heading-frame y (lateral: the heading frame turns the body's forward onto +x) and
    pelvis-frame x (SMPL's body x is left) flip sign; the pelvis tilt R becomes M R D (M = diag(1,-1,1)
    in the heading frame, D = diag(-1,1,1) in the body), whose 6D (first two rows) flips entries
    0, 4, 5; the lateral velocity and the yaw rate flip; the height stays."""
    x = np.array(x, dtype=np.float64)
    t = len(x)
    joints = x[:, ft.H_ROT].reshape(t, NUM_JOINTS, 6)[:, canonical.MIRROR]
    joints[:, 0] *= [-1.0, 1.0, 1.0, 1.0, -1.0, -1.0]
    joints[:, 1:, 1] *= -1.0  # relative position, heading frame: lateral
    joints[:, 1:, 3] *= -1.0  # bone direction, pelvis frame: left
    out = x.copy()
    out[:, ft.H_ROT] = joints.reshape(t, -1)
    out[:, ft.H_VEL.start + 1] *= -1.0
    out[:, ft.H_YAW_RATE] *= -1.0
    return out


def _mirror_error(m: HumanMotion) -> float:
    pos = canonical.joint_positions(m)
    x, _ = ft.features_from_positions(pos, m.offsets, m.fps)
    xm, _ = ft.features_from_positions(canonical.mirror_positions(pos), canonical.mirror_offsets(m.offsets), m.fps)
    return float(np.abs(xm - _mirror_features(x)).max())


def test_mirrored_features_are_the_mirror_of_the_features():
    """The channel mapping above is exact: the pelvis rest frame is left-right symmetric (before it
    was, the mean skeleton's 2.2 deg asymmetry left 0.039 here and 0.058 on a real walk). Mirroring
    twice gives the features back bit for bit."""
    m = _walk(4)
    assert _mirror_error(m) < EXACT
    pos = canonical.joint_positions(m)
    twice = canonical.mirror_positions(canonical.mirror_positions(pos))
    off = canonical.mirror_offsets(canonical.mirror_offsets(m.offsets))
    np.testing.assert_array_equal(ft.features_from_positions(twice, off, m.fps)[0],
                                  ft.features_from_positions(pos, m.offsets, m.fps)[0])


# The same CMU capture read from independently made files. Measured mean |difference| (bvh vs
# amass_like 02_01 / amc vs amass_like 02_02): relative positions 0.0032 / 0.0029, bone directions
# 0.0196 / 0.0181, pelvis tilt 0.0110 / 0.0106, height 0.00047 / 0.00046, root velocity 0.0100 /
# 0.0146, yaw rate 0.0171 / 0.0210; max over all channels 0.071 / 0.079. A one-frame misalignment
# already gives 0.009, 0.027, 0.012, -, 0.059, 0.336; another walk (02_02 vs 02_01) 0.032, 0.083, ...
GROUP_BOUNDS = {"rel": 0.005, "bones": 0.025, "tilt": 0.015, "height": 0.001, "vel": 0.02, "yaw": 0.03}
MAX_BOUND = 0.1
SAME_CAPTURE = [("cmu_bvh/cmu_02_01_walk.bvh", "amass_like/cmu_02_01_walk_poses.npz"),
                ("cmu_asf_amc/02/02_02.amc", "amass_like/cmu_02_02_poses.npz")]  # there is no 02_01.amc


@pytest.mark.parametrize(("first", "second"), SAME_CAPTURE, ids=["bvh-amass", "amc-amass"])
def test_the_same_capture_from_different_files(motions_dir, first, second):
    a, b = (ft.human_features(read_motion(motions_dir / p, fps=30.0)) for p in (first, second))
    assert a.shape == b.shape
    diff = np.abs(a - b)
    joints = diff[:, ft.H_ROT].reshape(len(a), NUM_JOINTS, 6)
    mean = {"rel": joints[:, 1:, :3].mean(), "bones": joints[:, 1:, 3:].mean(), "tilt": joints[:, 0].mean(),
            "height": diff[:, ft.H_HEIGHT].mean(), "vel": diff[:, ft.H_VEL].mean(), "yaw": diff[:, ft.H_YAW_RATE].mean()}
    over = {k: round(float(v), 4) for k, v in mean.items() if not v < GROUP_BOUNDS[k]}
    assert not over, f"mean |feature difference| over the bound: {over}"
    assert diff.max() < MAX_BOUND
