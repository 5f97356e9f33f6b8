"""Naming schemes, units, axes, joint maps and the rest-pose alignment, on small rigs written here."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from ikmr_cli.human.fk import human_fk
from ikmr_cli.human.motion import SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.io.bvh import parse_bvh, read_bvh
from ikmr_cli.io.naming import UnknownRigError, load_joint_map
from ikmr_cli.io.readers import MotionReadError
from ikmr_cli.io.rest_alignment import CHAIN_CHILD
from ikmr_cli.io.rig_units import UNITS_M
from ikmr_cli.io.rigs import to_human_motion
from ikmr_cli.io.source_motion import SourceMotion, source_positions

# A small human in metres, y-up, facing +z, +x on its left: (SMPL joint, parent, offset).
_LEFT = [("left_hip", "pelvis", (0.09, -0.05, 0.0)), ("left_knee", "left_hip", (0.01, -0.42, 0.01)),
         ("left_ankle", "left_knee", (0.0, -0.40, -0.03)), ("left_foot", "left_ankle", (0.0, -0.06, 0.13)),
         ("left_collar", "spine3", (0.04, 0.15, 0.0)), ("left_shoulder", "left_collar", (0.12, 0.03, -0.01)),
         ("left_elbow", "left_shoulder", (0.27, 0.0, 0.0)), ("left_wrist", "left_elbow", (0.25, 0.0, 0.0))]
_SPINE = [("spine1", "pelvis", (0.0, 0.10, -0.01)), ("spine2", "spine1", (0.0, 0.12, 0.0)),
          ("spine3", "spine2", (0.0, 0.12, 0.01)), ("neck", "spine3", (0.0, 0.20, -0.02)),
          ("head", "neck", (0.0, 0.10, 0.03))]
HUMAN = ([("pelvis", None, (0.0, 0.93, 0.0))] + _SPINE + _LEFT
         + [(j.replace("left", "right"), p.replace("left", "right"), (-o[0], o[1], o[2])) for j, p, o in _LEFT])
ENDS = {"left_foot": (0, 0, 0.05), "right_foot": (0, 0, 0.05), "head": (0, 0.15, 0), "left_wrist": (0.08, 0, 0),
        "right_wrist": (-0.08, 0, 0)}


def _names(pelvis, spine, neck, head, side, hip, knee, ankle, toe, collar, shoulder, elbow, wrist):
    """SMPL joint -> the rig's name (None: the rig has no such joint); ``{s}`` is the side prefix."""
    out = {"pelvis": pelvis, "spine1": spine[0], "spine2": spine[1], "spine3": spine[2], "neck": neck,
           "head": head}
    for name, pre in zip(("left", "right"), side, strict=True):
        for j, n in zip(("hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist"),
                        (hip, knee, ankle, toe, collar, shoulder, elbow, wrist), strict=True):
            out[f"{name}_{j}"] = None if n is None else n.format(s=pre)
    return out


RIGS = {
    "cmu-cgspeed": _names("Hips", ("LowerBack", "Spine", "Spine1"), "Neck1", "Head", ("Left", "Right"), "{s}UpLeg",
                          "{s}Leg", "{s}Foot", "{s}ToeBase", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"),
    "cmu-cgspeed-hip-knee": _names("Hips", ("lowerback", "Chest", "Chest2"), "Neck", "Head", ("Left", "Right"),
                                   "{s}Hip", "{s}Knee", "{s}Ankle", "{s}Toe", "{s}Collar", "{s}Shoulder",
                                   "{s}Elbow", "{s}Wrist"),
    "lafan1": _names("Hips", ("Spine", "Spine1", "Spine2"), "Neck", "Head", ("Left", "Right"), "{s}UpLeg", "{s}Leg",
                     "{s}Foot", "{s}Toe", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"),
    "mixamo": _names("mixamorig:Hips", ("mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"),
                     "mixamorig:Neck", "mixamorig:Head", ("Left", "Right"), "mixamorig:{s}UpLeg",
                     "mixamorig:{s}Leg", "mixamorig:{s}Foot", "mixamorig:{s}ToeBase", "mixamorig:{s}Shoulder",
                     "mixamorig:{s}Arm", "mixamorig:{s}ForeArm", "mixamorig:{s}Hand"),
    "reallusion-cc3": _names("CC_Base_Hip", ("CC_Base_Waist", "CC_Base_Spine01", "CC_Base_Spine02"),
                             "CC_Base_NeckTwist01", "CC_Base_Head", ("L", "R"), "CC_Base_{s}_Thigh", "CC_Base_{s}_Calf",
                             "CC_Base_{s}_Foot", "CC_Base_{s}_ToeBase", "CC_Base_{s}_Clavicle", "CC_Base_{s}_Upperarm",
                             "CC_Base_{s}_Forearm", "CC_Base_{s}_Hand"),
    "blender": _names("pelvis", ("spine", "spine.001", "spine.002"), "neck", "head", (".L", ".R"), "thigh{s}",
                      "shin{s}", "foot{s}", "toe{s}", "shoulder{s}", "upper_arm{s}", "forearm{s}", "hand{s}"),
    "daz-secondlife": _names("hip", ("abdomen", None, "chest"), "neck", "head", ("l", "r"), "{s}Thigh", "{s}Shin",
                             "{s}Foot", None, "{s}Collar", "{s}Shldr", "{s}ForeArm", "{s}Hand"),
}
UNKNOWN = {j: f"bn_{i:02d}" for i, j in enumerate(SMPL_JOINTS)}
Y_TO_Z = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # y-up -> z-up, facing +z -> -y


def _motion(frames: int = 6, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (T, 22, 3, 3) of a moving human and its pelvis path (T, 3) in metres, y-up."""
    rng = np.random.default_rng(seed)
    rots = Rotation.from_rotvec(rng.normal(0, 0.35, (frames * len(HUMAN), 3))).as_matrix()
    path = np.array([0.0, 0.93, 0.0]) + np.cumsum(rng.normal(0, 0.02, (frames, 3)), axis=0)
    return rots.reshape(frames, len(HUMAN), 3, 3), path


def write_bvh(path: Path, names: dict[str, str | None], *, unit_m: float = 1.0, z_up: bool = False,
              orders: str | list[str] = "ZYX", seed: int = 0, six_channels: bool = False,
              rest_turn: np.ndarray | None = None, displacements: bool = False) -> Path:
    """A BVH of the small human with the rig's names: joints the rig lacks are merged into their child
    (and hold no rotation), lengths in ``unit_m`` metres, y-up or z-up, any rotation channel order.
    ``rest_turn`` Q turns the rest skeleton (offsets Q o) and the rotations with it (root L Q^T, the
    others Q L Q^T), so the posed motion stays the same while the rest pose is not upright.
    ``six_channels``: every joint has position channels (its offset); ``displacements``: position
    channels hold the displacement from the OFFSET (Reallusion style) rather than the translation."""
    local, path_m = _motion(seed=seed)
    frame = Y_TO_Z if z_up else np.eye(3)
    turn = np.eye(3) if rest_turn is None else rest_turn
    local[:, 0] = local[:, 0] @ turn.T
    local[:, 1:] = turn @ local[:, 1:] @ turn.T
    present = [k for k, (j, _, _) in enumerate(HUMAN) if names[j] is not None]
    index = {j: k for k, (j, _, _) in enumerate(HUMAN)}
    local[:, [k for k in range(len(HUMAN)) if k not in present]] = np.eye(3)
    children: dict[str | None, list[int]] = {}
    offsets = {}
    for k, (_, parent, off) in enumerate(HUMAN):
        while parent is not None and names[parent] is None:  # merged into the grandparent
            off = np.add(off, HUMAN[index[parent]][2])
            parent = HUMAN[index[parent]][1]
        offsets[k] = frame @ turn @ np.asarray(off, dtype=float) / unit_m
        if k in present:
            children.setdefault(parent, []).append(k)
    order_of = {k: orders if isinstance(orders, str) else orders[n % len(orders)] for n, k in enumerate(present)}
    lines, walk = ["HIERARCHY"], []

    def emit(k: int, depth: int) -> None:
        j = HUMAN[k][0]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.6f}' for v in offsets[k])}")
        pos = "Xposition Yposition Zposition " if depth == 0 or six_channels else ""
        lines.append(f"{pad}  CHANNELS {6 if pos else 3} {pos}{' '.join(a + 'rotation' for a in order_of[k])}")
        walk.append(k)
        for c in children.get(j, []):
            emit(c, depth + 1)
        if j in ENDS:
            end = frame @ turn @ np.asarray(ENDS[j], dtype=float) / unit_m
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {' '.join(map(str, end))}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {local.shape[0]}", "Frame Time: 0.0333333"]
    for t in range(local.shape[0]):
        row = []
        for k in walk:
            if k == 0 or six_channels:
                row += list(frame @ path_m[t] / unit_m - (offsets[k] if displacements else 0)) if k == 0 \
                    else list(offsets[k] * (not displacements))
            r = Rotation.from_matrix(frame @ local[t, k] @ frame.T)
            row += list(r.as_euler(order_of[k], degrees=True))
        lines.append(" ".join(f"{v:.9f}" for v in row))
    path.write_text("\n".join(lines) + "\n")
    return path


def _positions(motion) -> np.ndarray:
    return human_fk(motion.quats, motion.root_pos, motion.offsets)[0]


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_each_naming_scheme_is_recognised_and_bones_align(tmp_path: Path, rig: str) -> None:
    motion = read_bvh(write_bvh(tmp_path / "a.bvh", RIGS[rig]))
    assert motion.format == f"bvh:{rig}"
    assert motion.joints_present == tuple(j for j in SMPL_JOINTS if RIGS[rig][j] is not None)
    # every SMPL bone whose two ends map to a source joint and its direct child points where the
    # source bone points, in every frame (the rest-pose alignment)
    local, _ = _motion()
    local[:, [k for k, h in enumerate(HUMAN) if RIGS[rig][h[0]] is None]] = np.eye(3)  # as written
    glob = np.empty_like(local)
    for k, (_, parent, _) in enumerate(HUMAN):
        glob[:, k] = local[:, k] if parent is None else glob[:, [h[0] for h in HUMAN].index(parent)] @ local[:, k]
    pos = _positions(motion)
    joints = [h[0] for h in HUMAN]
    checked = 0
    for j, c in enumerate(CHAIN_CHILD):
        a, b = SMPL_JOINTS[j], SMPL_JOINTS[c] if c >= 0 else None
        if b is None or RIGS[rig][a] is None or RIGS[rig][b] is None or HUMAN[joints.index(b)][1] != a:
            continue
        want = (Y_TO_Z @ (glob[:, joints.index(a)] @ np.asarray(HUMAN[joints.index(b)][2])).T).T
        got = pos[:, c] - pos[:, j]
        cos = np.sum(want * got, -1) / np.linalg.norm(want, axis=-1) / np.linalg.norm(got, axis=-1)
        assert cos.min() > 0.99999, (a, b)
        checked += 1
    assert checked >= 12
    if RIGS[rig]["spine2"] is None:  # a missing spine link turns with its parent
        np.testing.assert_allclose(np.abs(motion.quats[:, SMPL_JOINTS.index("spine2"), 0]), 1.0, atol=1e-9)


@pytest.mark.parametrize("unit", ["m", "cm", "cmu"])
def test_units_are_detected_from_the_height(tmp_path: Path, unit: str) -> None:
    ref = read_bvh(write_bvh(tmp_path / "m.bvh", RIGS["lafan1"]))
    got = read_bvh(write_bvh(tmp_path / f"{unit}.bvh", RIGS["lafan1"], unit_m=UNITS_M[unit]))
    np.testing.assert_allclose(got.root_pos, ref.root_pos, atol=1e-6)
    np.testing.assert_allclose(_positions(got), _positions(ref), atol=1e-6)
    # the root path is the source pelvis path scaled by the leg-length ratio, z-up
    _, path_m = _motion()
    ratio = got.root_pos[:, 2] / path_m[:, 1]
    assert np.ptp(ratio) < 1e-6 and 0.8 < ratio[0] < 1.2


def test_an_implausible_height_asks_for_the_unit(tmp_path: Path) -> None:
    bvh = write_bvh(tmp_path / "tiny.bvh", RIGS["lafan1"], unit_m=1e-4)  # 15000 units from head to ankle
    with pytest.raises(MotionReadError, match="cannot tell the length unit .* set unit_scale"):
        read_bvh(bvh)
    (tmp_path / "unit.json").write_text(json.dumps({"unit_scale": 1e-4}))
    ref = read_bvh(write_bvh(tmp_path / "m.bvh", RIGS["lafan1"]))
    np.testing.assert_allclose(read_bvh(bvh, joint_map=tmp_path / "unit.json").root_pos, ref.root_pos, atol=1e-6)


def test_z_up_and_any_channel_order_give_the_same_motion(tmp_path: Path) -> None:
    ref = read_bvh(write_bvh(tmp_path / "ref.bvh", RIGS["mixamo"]))
    other = read_bvh(write_bvh(tmp_path / "z.bvh", RIGS["mixamo"], z_up=True, orders=["XYZ", "YZX", "ZXY", "XZY"],
                               six_channels=True))
    np.testing.assert_allclose(_positions(other), _positions(ref), atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(other.quats * ref.quats, -1)), 1.0, atol=1e-6)


def test_a_rest_pose_that_is_not_upright_gives_the_same_motion(tmp_path: Path) -> None:
    ref = read_bvh(write_bvh(tmp_path / "ref.bvh", RIGS["lafan1"], unit_m=0.01))
    lying = Rotation.from_euler("x", 80, degrees=True).as_matrix()  # about the hips' left axis
    other = read_bvh(write_bvh(tmp_path / "lying.bvh", RIGS["lafan1"], unit_m=0.01, rest_turn=lying))
    np.testing.assert_allclose(_positions(other), _positions(ref), atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(other.quats * ref.quats, -1)), 1.0, atol=1e-6)


def test_position_channels_as_displacements_give_the_same_motion(tmp_path: Path) -> None:
    """Position channels holding the displacement from the OFFSET (the root's here is the pelvis height,
    the others' their bones) read like channels holding the translation itself."""
    ref = read_bvh(write_bvh(tmp_path / "ref.bvh", RIGS["reallusion-cc3"], unit_m=0.01, six_channels=True))
    moved = read_bvh(write_bvh(tmp_path / "moved.bvh", RIGS["reallusion-cc3"], unit_m=0.01, six_channels=True,
                               displacements=True))
    np.testing.assert_allclose(moved.root_pos, ref.root_pos, atol=1e-6)
    np.testing.assert_allclose(_positions(moved), _positions(ref), atol=1e-6)


def _under_a_reference_root(path: Path, out: Path, turn: np.ndarray, shift: np.ndarray) -> Path:
    """The BVH at ``path`` (pelvis channels XYZ position, ZYX rotation) below a new root that holds the
    whole motion's frame: the root turns by ``turn`` and sits at ``shift`` (six constant channels, like
    Reallusion's RL_BoneRoot); the pelvis's channels are re-expressed in the root's frame."""
    lines = path.read_text().splitlines()
    motion = lines.index("MOTION")
    rows = np.array([ln.split() for ln in lines[motion + 3:]], dtype=float)
    pelvis = Rotation.from_euler("ZYX", rows[:, 3:6], degrees=True).as_matrix()
    rows[:, 3:6] = Rotation.from_matrix(turn.T @ pelvis).as_euler("ZYX", degrees=True)
    rows[:, :3] = (rows[:, :3] - shift) @ turn
    offset = np.array(lines[3].split()[1:], dtype=float)  # the pelvis OFFSET, now in the root's frame
    lines[3] = "  OFFSET " + " ".join(f"{v:.9f}" for v in turn.T @ (offset - shift))
    root = list(shift) + list(Rotation.from_matrix(turn).as_euler("ZYX", degrees=True))
    hierarchy = ["HIERARCHY", "ROOT RL_BoneRoot", "{", "  OFFSET 0 0 0",
                 "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
                 lines[1].replace("ROOT", "JOINT"), *lines[2:motion], "}"]
    body = [" ".join(f"{v:.9f}" for v in root + list(row)) for row in rows]
    out.write_text("\n".join(hierarchy + lines[motion:motion + 3] + body) + "\n")
    return out


def test_a_static_reference_root_above_the_pelvis(tmp_path: Path) -> None:
    """A root above the pelvis that turns and shifts the whole motion (as CC3's RL_BoneRoot does): the
    pelvis's world position and rotation compose it, so the motion read is the same."""
    bvh = write_bvh(tmp_path / "ref.bvh", RIGS["reallusion-cc3"])
    turn = Rotation.from_euler("xz", [-90, 30], degrees=True).as_matrix()
    wrapped = _under_a_reference_root(bvh, tmp_path / "wrapped.bvh", turn, np.array([0.4, 0.0, -0.7]))
    ref, got = read_bvh(bvh), read_bvh(wrapped)
    assert got.format == "bvh:reallusion-cc3"
    np.testing.assert_allclose(got.root_pos, ref.root_pos, atol=1e-6)
    np.testing.assert_allclose(_positions(got), _positions(ref), atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(got.quats * ref.quats, -1)), 1.0, atol=1e-6)


def _with_a_link(src: SourceMotion, child: str, name: str, turn: np.ndarray) -> SourceMotion:
    """``src`` with an unmapped joint ``name`` halfway along the bone to ``child``, turning by ``turn``
    (T, 3, 3) from its parent; ``child`` keeps its world rotation and its half of the bone."""
    c = src.names.index(child)
    p = int(src.parents[c])
    order = [*range(c), None, *range(c, len(src.names))]  # the new joint goes just before the child
    where = {old: new for new, old in enumerate(order)} | {-1: -1}
    parents = np.array([where[p] if k is None else c if k == c else where[int(src.parents[k])] for k in order])
    offsets = np.stack([0.5 * src.offsets[c] if k is None else src.offsets[k] * (0.5 if k == c else 1.0)
                        for k in order])
    glob = np.stack([src.global_rot[:, p] @ turn if k is None else src.global_rot[:, k] for k in order], axis=1)
    return SourceMotion(names=tuple(name if k is None else src.names[k] for k in order), parents=parents,
                        offsets=offsets, global_rot=glob, root_pos=src.root_pos, fps=src.fps)


def test_an_animated_unmapped_link_is_composed_into_the_bone(tmp_path: Path) -> None:
    """An unmapped joint that turns between two mapped ones (a twist or share bone, CC3's second neck
    link) bends the source bone: SMPL's bone follows the source joints' world positions in every frame."""
    bvh = write_bvh(tmp_path / "a.bvh", RIGS["reallusion-cc3"])
    src = parse_bvh(bvh)
    turn = Rotation.from_rotvec(np.random.default_rng(1).normal(0, 0.3, (src.root_pos.shape[0], 3))).as_matrix()
    linked = _with_a_link(src, "CC_Base_L_Calf", "CC_Base_L_ThighShareBone", turn)
    motion = to_human_motion(bvh, linked, fmt="bvh")
    assert motion.format == "bvh:reallusion-cc3"
    source = source_positions(linked)
    want = (Y_TO_Z @ (source[:, linked.names.index("CC_Base_L_Calf")]
                      - source[:, linked.names.index("CC_Base_L_Thigh")]).T).T
    pos = _positions(motion)
    got = pos[:, SMPL_JOINTS.index("left_knee")] - pos[:, SMPL_JOINTS.index("left_hip")]
    cos = np.sum(want * got, -1) / np.linalg.norm(want, axis=-1) / np.linalg.norm(got, axis=-1)
    assert cos.min() > 0.99999
    straight = _positions(read_bvh(bvh))  # the link is not rigid: without it the knee sits elsewhere
    assert np.linalg.norm(straight[:, SMPL_JOINTS.index("left_knee")] - pos[:, SMPL_JOINTS.index("left_knee")],
                          axis=-1).max() > 0.02


def test_unit_override_in_a_joint_map(tmp_path: Path) -> None:
    bvh = write_bvh(tmp_path / "cm.bvh", RIGS["lafan1"], unit_m=0.01)
    auto = read_bvh(bvh)
    (tmp_path / "map.yaml").write_text("unit_scale: 0.02\nup_axis: y\nforward_axis: z\n")
    doubled = read_bvh(bvh, joint_map=tmp_path / "map.yaml")
    assert doubled.format == "bvh:lafan1"  # no joints in the map: the built-in names still apply
    # twice the unit makes the source twice as tall, so the leg ratio halves: the root path is unchanged
    np.testing.assert_allclose(doubled.root_pos, auto.root_pos, atol=1e-9)
    (tmp_path / "bad.yaml").write_text("unit_scale: -1\n")
    with pytest.raises(MotionReadError, match="bad.yaml: joint map unit_scale"):
        read_bvh(bvh, joint_map=tmp_path / "bad.yaml")


def test_daz_built_in_names_equal_a_hand_written_joint_map(tmp_path: Path) -> None:
    bvh = write_bvh(tmp_path / "daz.bvh", RIGS["daz-secondlife"], unit_m=0.01)
    built_in = read_bvh(bvh)
    joints = {src: smpl for smpl, src in RIGS["daz-secondlife"].items() if src is not None}
    (tmp_path / "daz.json").write_text(json.dumps({"joints": joints, "up_axis": "y", "unit_scale": 0.01}))
    (tmp_path / "daz.yaml").write_text(yaml.safe_dump({"joints": joints}))
    for map_file in ("daz.json", "daz.yaml"):
        mapped = read_bvh(bvh, joint_map=tmp_path / map_file)
        assert mapped.format == "bvh:joint-map" and mapped.joints_present == built_in.joints_present
        np.testing.assert_allclose(mapped.quats, built_in.quats, atol=1e-12)
        np.testing.assert_allclose(mapped.root_pos, built_in.root_pos, atol=1e-12)


def test_unknown_rig_gets_a_template_to_fill_in(tmp_path: Path) -> None:
    bvh = write_bvh(tmp_path / "odd.bvh", UNKNOWN)
    with pytest.raises(UnknownRigError) as err:
        read_bvh(bvh)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{bvh}: unknown rig")
    assert all(name in message for name in UNKNOWN.values())
    template = json.loads(re.search(r"template: (\{.*\})$", message).group(1))
    assert set(template["joints"]) == set(UNKNOWN.values()) and set(template["joints"].values()) == {""}
    template["joints"] = {UNKNOWN[j]: j for j in SMPL_JOINTS}  # the user fills it in
    (tmp_path / "odd.json").write_text(json.dumps(template))
    filled = read_bvh(bvh, joint_map=tmp_path / "odd.json")
    reference = read_bvh(write_bvh(tmp_path / "lafan.bvh", RIGS["lafan1"]))
    np.testing.assert_allclose(filled.quats, reference.quats, atol=1e-12)


def test_joint_map_errors_are_one_line(tmp_path: Path) -> None:
    bvh = write_bvh(tmp_path / "odd.bvh", UNKNOWN)
    cases = {
        "typo.json": ({"joints": {"bn_00": "pelvis", "nope": "head"}}, "names 'nope', which the skeleton lacks"),
        "target.json": ({"joints": {"bn_00": "hips"}}, "not SMPL joints"),
        "twice.json": ({"joints": {"bn_00": "pelvis", "bn_01": "pelvis"}}, "several source joints"),
        "short.json": ({"joints": {"bn_00": "pelvis"}}, "leaves left_hip, right_hip"),
        "axis.json": ({"up_axis": "w"}, "up_axis must be one of"),
        "keys.json": ({"jonts": {}}, "unknown keys"),
        "reference.json": ({"reference_pose": "tpose"}, "reference_pose must be one of rest, motion"),
    }
    for name, (content, reason) in cases.items():
        (tmp_path / name).write_text(json.dumps(content))
        with pytest.raises(MotionReadError, match=re.escape(reason)) as err:
            read_bvh(bvh, joint_map=tmp_path / name)
        assert "\n" not in str(err.value) and str(err.value).startswith(str(tmp_path))
    (tmp_path / "broken.json").write_text("{joints: ")
    with pytest.raises(MotionReadError, match="broken.json: joint map is not valid JSON"):
        load_joint_map(tmp_path / "broken.json")


def test_parents_of_the_smpl_chain_table() -> None:
    for j, c in enumerate(CHAIN_CHILD):
        assert c < 0 or SMPL_PARENTS[c] == j
