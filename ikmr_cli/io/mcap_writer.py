"""MCAP writer: a G1 trajectory that Foxglove plays back.

One ``foxglove.FrameTransforms`` message per frame on ``/tf`` (every link's pose in its parent link's
frame, the pelvis in ``world``), and one ``foxglove.JointStates`` message per frame on
``/joint_states`` (the 29 joints: position and velocity), and, when the source's foot contacts are known,
one ``google.protobuf.BoolValue`` per frame on ``/contacts/left`` and ``/contacts/right`` (plottable as
``.value``). Schemas are the protobuf ones of the maintained ``foxglove-schemas-protobuf`` package (and
protobuf's own well-known types), written through ``mcap-protobuf-support``.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from google.protobuf.wrappers_pb2 import BoolValue
from mcap_protobuf.writer import Writer
from scipy.spatial.transform import Rotation

from ikmr_cli.files import atomic
from ikmr_cli.robot.g1 import load_mj_model

TF_TOPIC = "/tf"
JOINT_TOPIC = "/joint_states"
CONTACT_TOPICS = ("/contacts/left", "/contacts/right")
WORLD_FRAME = "world"


@cache
def body_parents() -> tuple[int, ...]:
    """Parent index of each body (MJCF order, world excluded); -1 for the pelvis (parent: world)."""
    return tuple(int(p) - 1 for p in load_mj_model(scene=False).body_parentid[1:])


def local_transforms(body_pos_w: np.ndarray, body_quat_w: np.ndarray,
                     parents: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Each body's pose in its parent's frame: translations (T,B,3) and quaternions xyzw (T,B,4)."""
    par = np.array(parents)
    t, b = body_pos_w.shape[:2]
    rot = Rotation.from_quat(body_quat_w.reshape(-1, 4), scalar_first=True)
    ppos = np.where(par[None, :, None] >= 0, body_pos_w[:, np.maximum(par, 0)], 0.0)
    pquat = np.where(par[None, :, None] >= 0, body_quat_w[:, np.maximum(par, 0)], [1.0, 0.0, 0.0, 0.0])
    prot_inv = Rotation.from_quat(pquat.reshape(-1, 4), scalar_first=True).inv()
    trans = prot_inv.apply((body_pos_w - ppos).reshape(-1, 3)).reshape(t, b, 3)
    quat = (prot_inv * rot).as_quat().reshape(t, b, 4)
    return trans, quat


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def write_mcap(path: Path, arrays: dict) -> None:
    """Write the native trajectory arrays as an MCAP file (atomic)."""
    names = [str(b) for b in arrays["body_names"]]
    joints = [str(j) for j in arrays["joint_names"]]
    parents = body_parents()
    if len(parents) != len(names):
        raise ValueError(f"{len(names)} bodies in the trajectory, {len(parents)} in the G1 model")
    frame_of = [WORLD_FRAME if p < 0 else names[p] for p in parents]
    trans, quat = local_transforms(np.asarray(arrays["body_pos_w"], dtype=np.float64),
                                   np.asarray(arrays["body_quat_w"], dtype=np.float64), parents)
    q, qd = np.asarray(arrays["dof_pos"]).tolist(), np.asarray(arrays["dof_vel"]).tolist()
    trans, quat = trans.tolist(), quat.tolist()
    dt_ns = 1e9 / float(arrays["fps"])
    contacts = np.asarray(arrays["contacts"], dtype=bool).tolist() if "contacts" in arrays else None
    with atomic(Path(path)) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh)
        for f in range(len(q)):
            ns = int(round(f * dt_ns))
            stamp = _stamp(ns)
            tfs = [
                FrameTransform(timestamp=stamp, parent_frame_id=frame_of[b], child_frame_id=names[b],
                               translation=Vector3(x=p[0], y=p[1], z=p[2]),
                               rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]))
                for b, (p, r) in enumerate(zip(trans[f], quat[f], strict=True))
            ]
            writer.write_message(TF_TOPIC, FrameTransforms(transforms=tfs), log_time=ns, publish_time=ns)
            js = JointStates(timestamp=stamp, joints=[
                JointState(name=n, position=p, velocity=v) for n, p, v in zip(joints, q[f], qd[f], strict=True)
            ])
            writer.write_message(JOINT_TOPIC, js, log_time=ns, publish_time=ns)
            if contacts is not None:
                for topic, down in zip(CONTACT_TOPICS, contacts[f], strict=True):
                    writer.write_message(topic, BoolValue(value=down), log_time=ns, publish_time=ns)
        writer.finish()
