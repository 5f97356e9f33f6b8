"""Makes the shipped assets/g1/g1.xml and scene.xml from ../shared/robots/g1_29dof.json.

Run from the repo root: ``python scripts/make_g1_mjcf.py [--facts PATH]``. The output is committed;
the installed product never reads ../shared.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from xml.etree import ElementTree as ET

# Rotor armature of the Unitree motors (kg m^2), as used by public G1 MuJoCo configs; the parallel
# ankle/waist linkages (2 x 5020) get twice the 5020 value.
ARMATURE = {"7520-14": 0.010177520, "7520-22": 0.025101925, "5020": 0.003609725, "4010": 0.00425}
NATURAL_FREQ_HZ = 10.0  # PD design: kp = armature * w^2, kd = 2 * zeta * armature * w
DAMPING_RATIO = 2.0
EXCLUDE_PAIRS = [
    (a.format(side=side), b.format(side=side))
    for side in ("left", "right")
    for a, b in (("pelvis", "{side}_hip_roll_link"), ("pelvis", "{side}_hip_yaw_link"),
                 ("{side}_elbow_link", "{side}_wrist_pitch_link"), ("{side}_elbow_link", "{side}_wrist_yaw_link"))
]


def _fmt(v) -> str:
    return " ".join(f"{x:.7g}" for x in v)


def _armature(motor: str) -> float:
    if motor in ARMATURE:
        return ARMATURE[motor]
    if "5020" in motor:
        return 2 * ARMATURE["5020"]
    raise KeyError(f"unknown motor {motor!r}")


def build(facts: dict) -> tuple[ET.Element, ET.Element]:
    root = ET.Element("mujoco", model="g1_29dof")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.005", integrator="implicitfast")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="1", conaffinity="1", condim="3", friction="1 0.005 0.0001",
                  rgba="0.7 0.7 0.75 1")
    ET.SubElement(default, "joint", damping="0.0", frictionloss="0.0")
    ET.SubElement(default, "site", size="0.01", rgba="1 0 0 1", group="4")
    world = ET.SubElement(root, "worldbody")
    elems: dict[str, ET.Element] = {}
    actuated = []
    for b in facts["bodies"]:
        parent = world if b["parent"] is None else elems[b["parent"]]
        e = ET.SubElement(parent, "body", name=b["name"], pos=_fmt(b["pos"]), quat=_fmt(b["quat"]))
        elems[b["name"]] = e
        ET.SubElement(e, "inertial", pos=_fmt(b["inertia_pos"]), quat=_fmt(b["inertia_quat"]),
                      mass=f"{b['mass']:.7g}", diaginertia=_fmt(b["diag_inertia"]))
        for j in b["joints"]:
            if j["type"] == "free":
                ET.SubElement(e, "freejoint", name=j["name"])
                continue
            ET.SubElement(e, "joint", name=j["name"], type="hinge", axis=_fmt(j["axis"]),
                          range=_fmt(j["range"]), armature=f"{_armature(j['motor']):.7g}",
                          actuatorfrcrange=_fmt([-j["effort_limit_nm"], j["effort_limit_nm"]]))
            actuated.append(j)
        for g in b["collision_geoms"]:
            size = g["size"][:1] if g["type"] == "sphere" else g["size"][:2]
            ET.SubElement(e, "geom", name=g["name"], type=g["type"], size=_fmt(size), pos=_fmt(g["pos"]),
                          quat=_fmt(g["quat"]))
        for s in b["sites"]:
            ET.SubElement(e, "site", name=s["name"], pos=_fmt(s["pos"]))
    order = facts["dof_order"]
    by_name = {j["name"]: j for j in actuated}
    assert [j["name"] for j in actuated] == order, "body tree order differs from dof_order"
    # Collision capsules of a joint's grandparent/grandchild overlap at rest (pelvis/hip, elbow/wrist):
    # they are one mechanism, not a self-collision.
    contact = ET.SubElement(root, "contact")
    for b1, b2 in EXCLUDE_PAIRS:
        ET.SubElement(contact, "exclude", body1=b1, body2=b2)
    act = ET.SubElement(root, "actuator")
    w = 2 * math.pi * NATURAL_FREQ_HZ
    for name in order:
        j = by_name[name]
        arm = _armature(j["motor"])
        ET.SubElement(act, "position", name=name.replace("_joint", ""), joint=name,
                      kp=f"{arm * w * w:.6g}", kv=f"{2 * DAMPING_RATIO * arm * w:.6g}",
                      forcerange=_fmt([-j["effort_limit_nm"], j["effort_limit_nm"]]), ctrlrange=_fmt(j["range"]))
    # Home keyframe from the fact sheet (pelvis height and the named joint angles).
    import re

    qpos = [0.0, 0.0, facts["home_pose"]["pelvis_height_m"], 1.0, 0.0, 0.0, 0.0]
    for name in order:
        val = 0.0
        for pat, v in facts["home_pose"]["joint_pos"].items():
            if re.fullmatch(pat, name):
                val = v
        qpos.append(val)
    kf = ET.SubElement(root, "keyframe")
    ET.SubElement(kf, "key", name="home", qpos=_fmt(qpos), ctrl=_fmt(qpos[7:]))
    scene = ET.Element("mujoco", model="g1_29dof_scene")
    ET.SubElement(scene, "include", file="g1.xml")
    ET.SubElement(scene, "statistic", center="0 0 0.7", extent="1.6")
    vis = ET.SubElement(scene, "visual")
    ET.SubElement(vis, "global", offwidth="1280", offheight="720")
    asset = ET.SubElement(scene, "asset")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", rgb1="0.2 0.3 0.4",
                  rgb2="0.1 0.2 0.3", width="512", height="512")
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="8 8", reflectance="0.1")
    ET.SubElement(asset, "texture", name="skybox", type="skybox", builtin="gradient", rgb1="0.3 0.5 0.7",
                  rgb2="0 0 0", width="512", height="512")
    wb = ET.SubElement(scene, "worldbody")
    ET.SubElement(wb, "light", pos="0 0 3.5", dir="0 0 -1", directional="true")
    ET.SubElement(wb, "geom", name="floor", type="plane", size="0 0 0.05", material="grid")
    return root, scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--facts", default="../shared/robots/g1_29dof.json")
    ap.add_argument("--out", default="assets/g1")
    args = ap.parse_args()
    facts = json.loads(Path(args.facts).read_text())
    robot, scene = build(facts)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    header = "<!-- Unitree G1 29-DoF, written by scripts/make_g1_mjcf.py from g1_29dof.json. -->\n"
    for name, tree in (("g1.xml", robot), ("scene.xml", scene)):
        ET.indent(tree)
        (out / name).write_text(header + ET.tostring(tree, encoding="unicode") + "\n")
    print(f"wrote {out}/g1.xml, {out}/scene.xml")


if __name__ == "__main__":
    main()
