"""The shipped checkpoint (models/ikmr_g1) on real clips of every source kind that training never saw.

Held out of training by whole subject or performer (scripts/holdout.txt): CMU subjects 02, 07 and 131 in
every encoding (AMASS layout, BVH, ASF/AMC, the CC3 rig) and three ReActIdle performers. Each clip is
cut to its first CLIP_FRAMES frames so that the IK teacher (the reference) stays quick. The bars are the
real-sources issue's: every clip's mean key-body distance to the teacher <= 10 cm, pelvis height
within 5 cm of the teacher's, and no clip rejected by the guard. Wrong inputs (a person lying down:
a wrong up axis; arms swapped) must be rejected and redone by IK.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ikmr_cli import paths
from ikmr_cli.evaluate.quality import key_bodies
from ikmr_cli.human.motion import SMPL_JOINTS, HumanMotion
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


def _lying_down(motion: HumanMotion) -> HumanMotion:
    """A wrong up axis: the whole clip turned 90 degrees about the world x axis."""
    turn = Rotation.from_euler("x", 90, degrees=True)
    root = (turn * Rotation.from_quat(motion.quats[:, 0], scalar_first=True)).as_quat(scalar_first=True)
    quats = motion.quats.copy()
    quats[:, 0] = root
    return replace(motion, quats=quats, root_pos=turn.apply(motion.root_pos))


def _arms_swapped(motion: HumanMotion) -> HumanMotion:
    """A joint map with the arms swapped: each arm's rotations drive the other arm."""
    quats = motion.quats.copy()
    for part in ("collar", "shoulder", "elbow", "wrist"):
        left, right = SMPL_JOINTS.index(f"left_{part}"), SMPL_JOINTS.index(f"right_{part}")
        quats[:, [left, right]] = motion.quats[:, [right, left]]
    return replace(motion, quats=quats)


@pytest.mark.parametrize("wrong", [_lying_down, _arms_swapped], ids=["wrong-up-axis", "arms-swapped"])
def test_the_guard_rejects_a_wrong_input(shipped, held_out, wrong) -> None:
    model, card = shipped
    walk = held_out[HELD_OUT.index("cmu_bvh/cmu_02_01_walk.bvh")]
    ok, bad = retarget_clips(model, card, [walk, wrong(walk)], KIN)
    assert ok.guard.ok
    assert not bad.guard.ok, bad.guard
