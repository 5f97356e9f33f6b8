"""MCAP: read back with the mcap reader; /tf rebuilds every link's world pose, joint states match."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from ikmr_cli.io.mcap_writer import JOINT_TOPIC, TF_TOPIC, WORLD_FRAME, write_mcap
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import trajectory_arrays


def test_mcap_round_trip(tmp_path: Path) -> None:
    n, fps = 12, 30.0
    t = np.arange(n) / fps
    motion = RobotMotion(fps, np.stack([t, 0 * t, 0.8 + 0 * t], 1),
                         Rotation.from_euler("z", t[:, None]).as_quat(scalar_first=True),
                         0.2 * np.sin(t[:, None] + np.arange(29)), "test")
    kin = G1Kinematics()
    arrays = trajectory_arrays(motion, kin)
    path = tmp_path / "m.mcap"
    write_mcap(path, arrays)

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert schemas == {TF_TOPIC: "foxglove.FrameTransforms", JOINT_TOPIC: "foxglove.JointStates"}
        msgs = {TF_TOPIC: [], JOINT_TOPIC: []}
        for _, channel, message, proto in reader.iter_decoded_messages():
            msgs[channel.topic].append((message.log_time, proto))
    assert len(msgs[TF_TOPIC]) == n and len(msgs[JOINT_TOPIC]) == n
    assert [lt for lt, _ in msgs[TF_TOPIC]] == [round(i * 1e9 / fps) for i in range(n)]

    names = list(kin.body_names)
    for f in (0, n - 1):
        tfs = msgs[TF_TOPIC][f][1].transforms
        assert [tf.child_frame_id for tf in tfs] == names
        world: dict[str, tuple[np.ndarray, Rotation]] = {WORLD_FRAME: (np.zeros(3), Rotation.identity())}
        for tf in tfs:  # parents come first in MJCF order
            p, r = world[tf.parent_frame_id]
            local = np.array([tf.translation.x, tf.translation.y, tf.translation.z])
            q = tf.rotation
            world[tf.child_frame_id] = (p + r.apply(local), r * Rotation.from_quat([q.x, q.y, q.z, q.w]))
        pos = np.array([world[b][0] for b in names])
        np.testing.assert_allclose(pos, arrays["body_pos_w"][f], atol=1e-5)
        quat = np.array([world[b][1].as_quat(scalar_first=True) for b in names])
        dots = np.abs((quat * arrays["body_quat_w"][f]).sum(-1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-5)
        joints = msgs[JOINT_TOPIC][f][1].joints
        assert [j.name for j in joints] == list(arrays["joint_names"])
        np.testing.assert_allclose([j.position for j in joints], arrays["dof_pos"][f], atol=1e-6)
        np.testing.assert_allclose([j.velocity for j in joints], arrays["dof_vel"][f], atol=1e-5)
