"""The motion synthesiser: deterministic, AMASS layout, every kind, feet on the ground and not
sliding, human joint ranges, plausible speeds and flights."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import NUM_JOINTS
from ikmr_cli.human.skeleton import rest_offsets
from ikmr_cli.io.readers import read_motion
from ikmr_cli.synth.dataset import KINDS, sole_points, synthesize_clip, synthesize_dataset
from ikmr_cli.synth.pose import J

FPS = 30.0
WALKS = ("walk", "walk_slow", "walk_fast", "backwards", "turn", "sidestep", "jog")


def _kinematics(arrays: dict) -> dict:
    """Local quats, joint positions, global rotations and sole points of a clip, via human_fk."""
    n = arrays["poses"].shape[0]
    rotvec = arrays["poses"][:, : 3 * NUM_JOINTS].reshape(-1, 3)
    quats = Rotation.from_rotvec(rotvec).as_quat(scalar_first=True).reshape(n, NUM_JOINTS, 4)
    offsets = rest_offsets(str(arrays["gender"]), arrays["betas"])
    joints, rots = human_fk(quats, arrays["trans"] + offsets[0], offsets)
    return {"quats": quats, "joints": joints, "soles": sole_points(joints, rots, offsets)}


@pytest.fixture(scope="module")
def clips() -> dict[str, list[dict]]:
    """Two 6 s clips of every kind (different seeds, so different bodies)."""
    return {kind: [synthesize_clip(kind, seed, 6.0, FPS) for seed in (11, 12)] for kind in KINDS}


@pytest.fixture(scope="module")
def kin(clips) -> dict[str, list[dict]]:
    return {kind: [_kinematics(a) for a in arrays] for kind, arrays in clips.items()}


def test_amass_layout(clips):
    for kind, arrays in clips.items():
        for a in arrays:
            n = a["poses"].shape[0]
            assert n == int(6.0 * FPS), kind
            assert a["poses"].shape == (n, 156) and a["trans"].shape == (n, 3) and a["betas"].shape == (16,)
            assert not a["poses"][:, 66:].any() and not a["dmpls"].any() and a["dmpls"].shape == (n, 8)
            assert str(a["gender"]) in ("neutral", "male", "female")
            assert float(a["mocap_framerate"]) == FPS and int(a["ikmr_synth"]) == 1
            assert all(np.isfinite(v).all() for k, v in a.items() if k != "gender"), kind


def test_same_seed_same_arrays_other_seed_differs():
    a, b = synthesize_clip("transition", 5, 4.0), synthesize_clip("transition", 5, 4.0)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    c = synthesize_clip("transition", 6, 4.0)
    assert not np.array_equal(a["poses"], c["poses"])


def test_given_body_is_used():
    betas = np.r_[1.5, np.zeros(9)]
    a = synthesize_clip("walk", 1, 2.0, betas=betas, gender="female")
    assert str(a["gender"]) == "female" and a["betas"][0] == 1.5 and not a["betas"][1:].any()


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="unknown motion kind 'moonwalk'"):
        synthesize_clip("moonwalk", 0, 2.0)
    with pytest.raises(ValueError, match="fps"):
        synthesize_clip("walk", 0, 2.0, fps=0.0)
    with pytest.raises(ValueError, match="unknown motion kind"):
        synthesize_dataset("unused", 2, kinds=["walk", "moonwalk"])


def test_feet_on_the_ground(clips, kin):
    """The lowest sole point touches z = 0 on every grounded frame; no sole or toe goes below it."""
    for kind, ks in kin.items():
        for k in ks:
            lowest = k["soles"][..., 2].min(axis=1)
            assert lowest.min() > -1e-6, kind
            assert k["joints"][:, [J["left_foot"], J["right_foot"]], 2].min() > -1e-6, kind
            if kind not in ("jump", "jump_forward", "run", "jog", "transition"):
                np.testing.assert_allclose(lowest, 0.0, atol=1e-6, err_msg=kind)


def test_stance_feet_do_not_slide(kin):
    """Horizontal speed of sole points while they are on the ground (< 5 mm up): cm/s, not m/s."""
    for kind in (*WALKS, "run", "squat", "kick", "jump"):
        for k in kin[kind]:
            soles = k["soles"]
            on = (soles[1:, :, 2] < 0.005) & (soles[:-1, :, 2] < 0.005)
            speed = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1)[on] * FPS
            assert on.mean() > 0.1, kind
            assert speed.mean() < 0.08 and np.percentile(speed, 90) < 0.15, (kind, speed.mean())


def _contact_slip(soles: np.ndarray, fps: float = FPS) -> float:
    """Mean horizontal speed (cm/s) of each foot's contact point while the foot is down, as
    ``ikmr validate`` judges foot skating: a foot is down when its lowest sole point is within 3 cm of
    the floor and moves vertically slower than 0.3 m/s; its contact moves with the sole points within
    5 mm of its lowest one."""
    slips, down = [], []
    for foot in (soles[:, :2], soles[:, 2:]):
        z = foot[..., 2]
        low = z.min(axis=1)
        vz = np.abs(np.gradient(low, 1.0 / fps))
        down.append((low <= 0.03) & (vz <= 0.3))
        touching = z <= low[:, None] + 0.005
        step = (np.diff(foot[..., :2], axis=0) * touching[:-1, :, None]).sum(1) / touching[:-1].sum(1)[:, None]
        slips.append(np.linalg.norm(step, axis=1) * fps)
    down, slips = np.stack(down, 1), np.stack(slips, 1)
    both = down[1:] & down[:-1]
    return float(slips[both].mean() * 100.0)


def test_locomotion_is_planted_and_smooth(kin):
    """Gaits plant their feet the way a validator sees it (under 1.5 cm/s of contact slip for walks,
    2 cm/s for jogs, 5 cm/s for runs, whose toe-off and touchdown frames are the briefest; the old
    synthesiser's walks slid 8 cm/s and more), and the pelvis's vertical acceleration stays within
    1.25 g for walks, 2.5 g for jogs and runs (no impulsive landings; run flights are ballistic)."""
    limits = {kind: (1.5, 1.25) for kind in (*WALKS, "turn_in_place")} | {"jog": (2.0, 2.5), "run": (5.0, 2.5)}
    for kind, (slip, accel) in limits.items():
        for k in kin[kind]:
            assert _contact_slip(k["soles"]) < slip, (kind, _contact_slip(k["soles"]))
            az = np.diff(k["joints"][:, 0, 2], 2) * FPS**2
            assert np.abs(az).max() < accel * 9.81, (kind, np.abs(az).max() / 9.81)


def test_joint_ranges(kin):
    """Knees and elbows are hinges flexing one way only, 0 .. 150 degrees."""
    hinges = {"left_knee": (0, 1), "right_knee": (0, 1), "left_elbow": (1, -1), "right_elbow": (1, 1)}
    for kind, ks in kin.items():
        for k in ks:
            for name, (axis, sign) in hinges.items():
                rotvec = Rotation.from_quat(k["quats"][:, J[name]], scalar_first=True).as_rotvec()
                flex = np.degrees(sign * rotvec[:, axis])
                assert flex.min() > -0.01 and flex.max() < 150.01, (kind, name, flex.min(), flex.max())
                others = np.delete(rotvec, axis, axis=1)
                assert np.abs(others).max() < 1e-9, (kind, name)


def test_speeds_and_flights(kin):
    """Walks move at walking speed, runs faster; jumps leave the ground, in place or forward."""
    def speed(k: dict) -> float:
        pelvis = k["joints"][:, 0, :2]
        return float(np.linalg.norm(pelvis[-1] - pelvis[FPS.__int__()]) / (pelvis.shape[0] / FPS - 1.0))

    for k in kin["walk"]:
        assert 0.6 < speed(k) < 1.8
    for k in kin["run"]:
        assert speed(k) > 2.0
    for kind in ("reach", "wave", "punch", "squat", "bend", "turn_in_place"):
        assert all(speed(k) < 0.15 for k in kin[kind]), kind
    for kind in ("jump", "jump_forward"):
        for k in kin[kind]:
            assert k["soles"][..., 2].min(axis=1).max() > 0.08, kind
    assert min(speed(k) for k in kin["jump_forward"]) > max(speed(k) for k in kin["jump"])


def test_motion_kinds_look_different(kin):
    """Squats go down, waves raise a hand above the head, kicks raise a foot."""
    for k in kin["squat"]:
        assert np.ptp(k["joints"][:, 0, 2]) > 0.15
    for k in kin["wave"]:
        wrists = k["joints"][:, [J["left_wrist"], J["right_wrist"]], 2].max()
        assert wrists > k["joints"][:, J["head"], 2].min()
    for k in kin["kick"]:
        assert k["soles"][..., 2].max() > 0.3


def test_dataset_every_kind_loads_through_the_reader(tmp_path):
    summary = synthesize_dataset(tmp_path, n_clips=len(KINDS), seed=3, minutes=len(KINDS) * 2.5 / 60)
    assert set(summary.per_kind) == set(KINDS) and len(summary.files) == len(KINDS)
    assert summary.frames == sum(read_motion(p).num_frames for p in summary.files)
    assert summary.seconds == pytest.approx(summary.frames / 30.0)
    for path in summary.files:
        assert path.parent.parent == tmp_path / "IKMRSynth" and path.parent.name.startswith("S")
        assert path.name.endswith("_poses.npz") and path.name.split("_")[0] in {k.split("_")[0] for k in KINDS}
        motion = read_motion(path)
        with np.load(path, allow_pickle=False) as npz:
            assert int(npz["ikmr_synth"]) == 1
            np.testing.assert_allclose(motion.root_pos, npz["trans"] + motion.offsets[0])
        assert motion.fps == 30.0 and motion.num_frames >= 60
    assert not list(tmp_path.rglob("*.tmp"))
    again = synthesize_dataset(tmp_path / "again", n_clips=len(KINDS), seed=3, minutes=len(KINDS) * 2.5 / 60)
    for a, b in zip(summary.files, again.files, strict=True):
        with np.load(a) as x, np.load(b) as y:
            assert x.files == y.files and all(np.array_equal(x[k], y[k]) for k in x.files)
