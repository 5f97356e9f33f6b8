"""The shipped checkpoint (models/ikmr_g1) on real clips of every source kind that training never saw.

Held out of training by whole subject or performer (scripts/holdout.txt): CMU subjects 02, 07 and 131 in
every encoding (AMASS layout, BVH, ASF/AMC, the CC3 rig) and three ReActIdle performers. Each clip is
cut to its first CLIP_FRAMES frames so that the IK teacher (the reference) stays quick. The bars are the
real-sources issue's: every clip's mean key-body distance to the teacher <= 10 cm, pelvis height
within 5 cm of the teacher's, and no clip rejected by the guard. Wrong joint maps (a wrong up axis,
the arms swapped) must be rejected; a wrong unit scale changes nothing (inputs are in leg lengths).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli import paths
from ikmr_cli.evaluate.quality import key_bodies
from ikmr_cli.human.motion import HumanMotion
from ikmr_cli.io.readers import read_motion
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import feature_kind, load_checkpoint
from ikmr_cli.pipeline.infer import retarget_clips
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.teacher import retarget_ik

CLIP_FRAMES = 150  # 5 s at the model rate
HELD_OUT = (
    "amass_like/cmu_02_05_poses.npz", "amass_like/cmu_131_04_poses.npz", "amass_like/cmu_07_03_poses.npz",
    "cmu_bvh/cmu_02_01_walk.bvh", "cmu_bvh/cmu_131_03_start_hop_stop_mj.bvh",
    "cmu_asf_amc/02/02_02.amc", "cmu_asf_amc/131/131_06.amc",
    "cmu_cc3_bvh/007_01.bvh", "cmu_cc3_bvh/007_04.bvh",
    "reactidle_bvh/000_genuine.bvh", "reactidle_bvh/014_genuine.bvh",
)
KIN = G1Kinematics()


def _cut(motion: HumanMotion, frames: int = CLIP_FRAMES) -> HumanMotion:
    return replace(motion, root_pos=motion.root_pos[:frames], quats=motion.quats[:frames])


@pytest.fixture(scope="module")
def shipped() -> tuple:
    return load_checkpoint(paths.DEFAULT_CHECKPOINT)


@pytest.fixture(scope="module")
def held_out(motions_dir: Path) -> list[HumanMotion]:
    return [_cut(read_motion(motions_dir / name, fps=ft.MODEL_FPS)) for name in HELD_OUT]


def test_the_shipped_checkpoint_reads_positions(shipped) -> None:
    assert feature_kind(shipped[1]) == ft.POSITIONS


def test_held_out_real_clips_match_the_teacher(shipped, held_out) -> None:
    model, card = shipped
    outs = retarget_clips(model, card, held_out, KIN)
    problems = []
    for name, human, out in zip(HELD_OUT, held_out, outs, strict=True):
        teacher = retarget_ik(human)
        dist = np.linalg.norm(key_bodies(out.motion, KIN) - key_bodies(teacher, KIN), axis=-1).mean()
        height = float(np.mean(out.motion.root_pos[:, 2] - teacher.root_pos[:, 2]))
        if dist > 0.10 or abs(height) > 0.05 or not out.guard.ok:
            problems.append(f"{name}: key bodies {100 * dist:.1f} cm from the teacher, pelvis {100 * height:+.1f} cm, "
                            f"guard {out.guard.reason or 'ok'}")
    assert not problems, "\n".join(problems)


CMU_MAP = {
    "Hips": "pelvis", "LeftUpLeg": "left_hip", "LeftLeg": "left_knee", "LeftFoot": "left_ankle",
    "LeftToeBase": "left_foot", "RightUpLeg": "right_hip", "RightLeg": "right_knee", "RightFoot": "right_ankle",
    "RightToeBase": "right_foot", "LowerBack": "spine1", "Spine": "spine2", "Spine1": "spine3", "Neck": "neck",
    "Head": "head", "LeftShoulder": "left_collar", "LeftArm": "left_shoulder", "LeftForeArm": "left_elbow",
    "LeftHand": "left_wrist", "RightShoulder": "right_collar", "RightArm": "right_shoulder",
    "RightForeArm": "right_elbow", "RightHand": "right_wrist",
}
SWAP = {"left_": "right_", "right_": "left_"}
WALK = "cmu_bvh/cmu_02_01_walk.bvh"


def _read_with(motions_dir: Path, tmp_path: Path, **joint_map) -> HumanMotion:
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"joints": CMU_MAP} | joint_map))
    return _cut(read_motion(motions_dir / WALK, joint_map=path, fps=ft.MODEL_FPS))


def _arms_swapped() -> dict:
    arms = ("collar", "shoulder", "elbow", "wrist")
    return {"joints": {k: next((SWAP[p] + v[len(p):] for p in SWAP if v.startswith(p) and v.endswith(arms)), v)
                       for k, v in CMU_MAP.items()}}


@pytest.mark.parametrize("wrong", [{"up_axis": "z"}, {"up_axis": "-y"}, _arms_swapped()],
                         ids=["wrong-up-axis", "upside-down", "arms-swapped"])
def test_the_guard_rejects_a_wrong_input(shipped, motions_dir, tmp_path, wrong) -> None:
    """A joint map with a wrong up axis or the arms swapped: the clip is rejected (and, in the converter,
    redone by IK); the right map on the same file passes."""
    model, card = shipped
    right, bad = (_read_with(motions_dir, tmp_path, **m) for m in ({}, wrong))
    ok, rejected = retarget_clips(model, card, [right, bad], KIN)
    assert ok.guard.ok, ok.guard
    assert not rejected.guard.ok, rejected.guard


def test_a_wrong_unit_scale_changes_nothing(shipped, motions_dir, tmp_path) -> None:
    """A BVH/ASF rig's unit is absorbed by the reader (it fits the rig to the SMPL skeleton); a clip that
    reaches the network in the wrong unit anyway (here centimetres: skeleton and root 100x) gives the
    same robot motion, because every input is measured in leg lengths: nothing for the guard to catch."""
    model, card = shipped
    metres = _read_with(motions_dir, tmp_path)
    scaled = replace(metres, root_pos=100 * metres.root_pos, offsets=100 * metres.offsets)
    a, b = retarget_clips(model, card, [metres, scaled], KIN)
    assert a.guard.ok and b.guard.ok
    dist = np.linalg.norm(key_bodies(a.motion, KIN) - key_bodies(b.motion, KIN), axis=-1)
    assert dist.mean() < 0.01


def test_other_encodings_give_the_same_robot(shipped, held_out, reexpress) -> None:
    """A held-out clip re-encoded with other rest poses, bone axes and twists (every joint's frame turned
    by a random constant rotation: the joint positions stay), and the same clip moved 5 m and turned
    by 2 rad: the robot's key bodies stay within 1 cm (the moved one, once moved back)."""
    model, card = shipped
    clip = held_out[HELD_OUT.index("cmu_asf_amc/02/02_02.amc")]
    twisted = reexpress(clip, Rotation.random(len(clip.offsets), random_state=7).as_matrix())
    turn = Rotation.from_euler("z", 2.0)
    root = (turn * Rotation.from_quat(clip.quats[:, 0], scalar_first=True)).as_quat(scalar_first=True)
    quats = clip.quats.copy()
    quats[:, 0] = root
    moved = replace(clip, quats=quats, root_pos=turn.apply(clip.root_pos) + [5.0, -3.0, 0.0])
    base, other, away = retarget_clips(model, card, [clip, twisted, moved], KIN)
    ref = key_bodies(base.motion, KIN)
    assert np.linalg.norm(key_bodies(other.motion, KIN) - ref, axis=-1).max() < 0.01
    turned = turn.inv().apply(key_bodies(away.motion, KIN).reshape(-1, 3)).reshape(ref.shape)
    back = turned - (turned[0, 0] - ref[0, 0])  # the robot moves by the scaled offset: align the first pelvis
    assert np.linalg.norm(back - ref, axis=-1).mean() < 0.01
