from __future__ import annotations

import mujoco

from ikmr_cli.model import topology as topo
from ikmr_cli.robot import g1


def test_every_g1_dof_is_grouped_exactly_once():
    hinges = [h for limb in topo.ROBOT_LIMBS.values() for h in limb]
    assert sorted(hinges) == sorted(g1.DOF_ORDER) and len(hinges) == 29
    sizes = {limb: len(h) for limb, h in topo.ROBOT_LIMBS.items()}
    assert sizes == {"left_hip": 3, "right_hip": 3, "left_knee": 1, "right_knee": 1, "left_ankle": 2,
                     "right_ankle": 2, "waist": 3, "left_shoulder": 3, "right_shoulder": 3, "left_elbow": 1,
                     "right_elbow": 1, "left_wrist": 3, "right_wrist": 3}
    groups = topo.robot_groups()
    assert len(groups) == topo.ROBOT.size == 31


def test_homeomorphic_pooling():
    """Both skeletons pool onto every primal node, and a pooled edge is a primal edge."""
    for skel, groups in ((topo.HUMAN, topo.human_groups()), (topo.ROBOT, topo.robot_groups())):
        assert set(groups) == set(range(topo.PRIMAL.size))
        for child, parent in enumerate(skel.parents):
            if parent < 0:
                continue
            a, b = groups[child], groups[parent]
            assert a == b or topo.PRIMAL.parents[a] == b, (skel.names[child], skel.names[parent])


def test_robot_chain_matches_the_mjcf():
    model = g1.load_mj_model(scene=False)
    for i, name in enumerate(g1.DOF_ORDER):
        body = model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        parent = model.body(model.body_parentid[body]).name
        expect = topo.ROBOT.names[topo.ROBOT.parents[i]]
        assert parent == "pelvis" and expect == "pelvis" or parent.replace("_link", "_joint") == expect or (
            parent == "torso_link" and expect == "waist_pitch_joint"), (name, parent, expect)


def test_channel_maps_cover_the_features():
    assert topo.human_channel_nodes().max() == topo.HUMAN.size - 1
    assert set(topo.robot_channel_nodes()) == set(range(topo.ROBOT.size))
