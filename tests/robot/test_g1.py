"""The shipped G1 MJCF and G1Spec against the fact sheet (../shared/robots/g1_29dof.json)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ikmr_cli import paths
from ikmr_cli.robot.g1 import DOF_ORDER, KEY_BODIES, load_mj_model, load_spec


@pytest.fixture(scope="module")
def facts(shared_dir: Path) -> dict:
    return json.loads((shared_dir / "robots" / "g1_29dof.json").read_text())


@pytest.fixture(scope="module")
def fact_joints(facts: dict) -> dict[str, dict]:
    return {j["name"]: j for b in facts["bodies"] for j in b["joints"] if j["type"] == "hinge"}


def test_joint_order_axes_and_ranges_match_facts(facts: dict, fact_joints: dict) -> None:
    model = load_mj_model(scene=False)
    assert list(DOF_ORDER) == facts["dof_order"]
    hinges = [
        model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert hinges == facts["dof_order"]
    for name in DOF_ORDER:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        np.testing.assert_allclose(model.jnt_axis[jid], fact_joints[name]["axis"], atol=1e-9)
        np.testing.assert_allclose(model.jnt_range[jid], fact_joints[name]["range"], atol=1e-9)


def test_body_tree_and_masses_match_facts(facts: dict) -> None:
    model = load_mj_model(scene=False)
    for body in facts["bodies"]:
        b = model.body(body["name"])
        parent = model.body(int(b.parentid[0])).name
        assert parent == (body["parent"] or "world")
        np.testing.assert_allclose(b.mass[0], body["mass"], rtol=1e-6)
        np.testing.assert_allclose(model.body_pos[b.id], body["pos"], atol=1e-9)
    assert model.nbody - 1 == len(facts["bodies"])
    assert model.body_mass.sum() == pytest.approx(facts["total_mass_kg"], abs=1e-3)
    assert model.body_mass.sum() == pytest.approx(33.34, abs=0.01)


def test_spec_limits_match_facts(fact_joints: dict) -> None:
    spec = load_spec()
    assert spec.joint_names == DOF_ORDER
    np.testing.assert_allclose(spec.lower, [fact_joints[n]["range"][0] for n in DOF_ORDER])
    np.testing.assert_allclose(spec.upper, [fact_joints[n]["range"][1] for n in DOF_ORDER])
    np.testing.assert_allclose(spec.vel_limit, [fact_joints[n]["velocity_limit_rad_s"] for n in DOF_ORDER])
    np.testing.assert_allclose(spec.effort_limit, [fact_joints[n]["effort_limit_nm"] for n in DOF_ORDER])


def test_key_bodies_soles_and_palms(facts: dict) -> None:
    spec = load_spec()
    assert set(KEY_BODIES.values()) <= set(spec.body_names)
    assert {
        "pelvis",
        "torso",
        "left_hip",
        "right_knee",
        "left_ankle",
        "right_shoulder",
        "left_elbow",
        "right_wrist",
    } <= set(spec.key_bodies)
    fact_bodies = {b["name"]: b for b in facts["bodies"]}
    for side, sole in spec.soles.items():
        capsules = [g for g in fact_bodies[sole.body]["collision_geoms"] if g["type"] == "capsule"]
        assert len(sole.points) == 2 * len(capsules) == 14, side
        np.testing.assert_allclose(sole.radius, 0.01)
        # The sole points straddle each capsule centre: their mean is the capsules' mean centre.
        np.testing.assert_allclose(
            sole.points.mean(0), np.mean([g["pos"] for g in capsules], axis=0), atol=1e-9
        )
    for side, palm in spec.palms.items():
        site = next(s for s in fact_bodies[palm.body]["sites"] if s["name"] == f"{side}_palm")
        np.testing.assert_allclose(palm.pos, site["pos"])


def test_scene_adds_a_floor_for_another_xml(tmp_path: Path) -> None:
    other = tmp_path / "g1_copy.xml"
    other.write_text(paths.G1_XML.read_text())
    plane = mujoco.mjtGeom.mjGEOM_PLANE
    assert any(load_mj_model(other).geom_type == plane)
    assert not any(load_mj_model(other, scene=False).geom_type == plane)
    assert any(load_mj_model().geom_type == plane)
    assert load_spec(other).joint_names == DOF_ORDER


def test_effort_limits_from_forcerange_or_motor_ctrlrange(tmp_path: Path) -> None:
    """Other G1 MJCFs put torque limits on the actuator (forcerange) or use plain torque motors."""
    expected = load_spec().effort_limit
    text = re.sub(r' actuatorfrcrange="[^"]*"', "", paths.G1_XML.read_text())
    by_forcerange = tmp_path / "forcerange.xml"
    by_forcerange.write_text(text)
    np.testing.assert_allclose(load_spec(by_forcerange).effort_limit, expected)
    motors = re.sub(
        r'<position name="(\w+)" joint="(\w+)" [^/]*forcerange="([^"]*)"[^/]*/>',
        r'<motor name="\1" joint="\2" ctrlrange="\3" />',
        text,
    )
    by_motor = tmp_path / "motor.xml"
    by_motor.write_text(motors)
    assert "<position" not in motors
    np.testing.assert_allclose(load_spec(by_motor).effort_limit, expected)


def test_bad_xml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="broken.xml"):
        load_spec(bad)
    no_arm = tmp_path / "no_arm.xml"
    no_arm.write_text(paths.G1_XML.read_text().replace('"left_elbow_joint"', '"left_elbow"'))
    with pytest.raises(ValueError, match="no_arm.xml.*left_elbow_joint"):
        load_spec(no_arm)


def test_sphere_feet_and_missing_palms(tmp_path: Path) -> None:
    """Unitree's own G1 MJCF has sphere feet and no palm sites; the spec still loads."""
    text = re.sub(
        r'(name="\w+_foot\d_collision") type="capsule" size="([\d.]+) [\d.]+"',
        r'\1 type="sphere" size="\2"',
        paths.G1_XML.read_text(),
    )
    text = re.sub(r'<site name="\w+_palm"[^/]*/>', "", text)
    other = tmp_path / "unitree_like.xml"
    other.write_text(text)
    spec = load_spec(other)
    for side, sole in spec.soles.items():
        assert len(sole.points) == 7, side
        np.testing.assert_allclose(sole.radius, 0.01)
    with pytest.raises(ValueError, match="unitree_like.xml.*left_palm"):
        _ = spec.palms
