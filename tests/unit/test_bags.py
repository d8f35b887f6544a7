"""Recordings (``pccl_msgs_py.bags``): a rosbag2 MCAP folder whose topics, types and stamps
any rosbag2 reader sees as the contract's, and clear errors for paths that hold no bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from pccl_msgs_py.bags import BagError, BagWriter, read_bag, topic_name
from pccl_msgs_py.contract import JOINT_NAMES

Q = np.array([0.1, -1.2, 0.3, 0.4, -0.5, 0.6])


def write_sample(path: Path, namespace: str = "") -> None:
    with BagWriter(path, namespace) as w:
        w.epsilon(1_000, 0.02)
        w.goal(1_000, [0.4, 0.1, 0.3], [0.0, 1.0, 0.0, 0.0])
        w.joint_state(1_000, Q)
        w.tool_pose(1_000, [0.5, 0.0, 0.6], [0.0, 0.0, 0.0, 1.0])
        w.command(1_500, np.full(6, 0.01))
        w.joint_state(2_000_000_123, Q + 0.01)
        w.reach_result(2_000_000_123, "OK", "reached in 1 steps",
                       {"success": "true", "steps": "1"})


def test_a_bag_is_rosbag2_mcap_with_the_contract_types(tmp_path: Path) -> None:
    bag = tmp_path / "rec"
    write_sample(bag)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 7
    assert [p for p in bag.iterdir() if p.suffix == ".mcap"] == [bag / "rec.mcap"]
    with AnyReader([bag]) as reader:  # an independent read, as ros2 bag or Foxglove would
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {"/joint_states": "sensor_msgs/msg/JointState",
                         "/pccl/ee_pose": "geometry_msgs/msg/PoseStamped",
                         "/pccl/goal": "geometry_msgs/msg/PoseStamped",
                         "/pccl/joint_increment": "sensor_msgs/msg/JointState",
                         "/pccl/epsilon": "std_msgs/msg/Float64",
                         "/pccl/reach_result": "diagnostic_msgs/msg/DiagnosticStatus"}
        joints = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()
                  if c.topic == "/joint_states"]
    (_, first), (t1, second) = joints
    assert list(first.name) == list(JOINT_NAMES)
    np.testing.assert_array_equal(first.position, Q)
    assert (t1, second.header.stamp.sec, second.header.stamp.nanosec) == (2_000_000_123, 2, 123)


def test_read_bag_gives_every_message_in_time_order(tmp_path: Path) -> None:
    write_sample(tmp_path / "rec")
    messages = list(read_bag(tmp_path / "rec"))
    assert [m.t_ns for m in messages] == sorted(m.t_ns for m in messages)
    by_topic = {m.topic: m for m in messages}
    assert by_topic["pccl/goal"].fields == {"frame_id": "base_link",
                                             "position": [0.4, 0.1, 0.3],
                                             "quat_xyzw": [0.0, 1.0, 0.0, 0.0]}
    assert by_topic["pccl/epsilon"].fields == {"data": 0.02}
    assert by_topic["pccl/reach_result"].fields == {
        "level": 0, "message": "reached in 1 steps", "values": {"success": "true", "steps": "1"}}
    assert by_topic["pccl/joint_increment"].fields["position"] == [0.01] * 6
    # the .mcap alone reads the same as its folder
    assert list(read_bag(tmp_path / "rec" / "rec.mcap")) == messages


def test_a_namespaced_bag_keeps_its_namespace_and_reads_the_same(tmp_path: Path) -> None:
    write_sample(tmp_path / "ns", namespace="/arm_left")
    with AnyReader([tmp_path / "ns"]) as reader:
        assert "/arm_left/joint_states" in {c.topic for c in reader.connections}
    assert {m.topic for m in read_bag(tmp_path / "ns")} >= {"joint_states", "pccl/goal"}
    assert topic_name("", "joint_states") == "/joint_states"
    assert topic_name("arm_left/", "pccl/goal") == "/arm_left/pccl/goal"


def test_a_recording_never_overwrites_or_mixes(tmp_path: Path) -> None:
    write_sample(tmp_path / "rec")
    with pytest.raises(BagError, match="already exists and is not an empty folder"):
        BagWriter(tmp_path / "rec")
    with pytest.raises(BagError, match="is not a folder"):
        BagWriter(tmp_path / "missing" / "rec")
    (tmp_path / "empty").mkdir()
    with BagWriter(tmp_path / "empty") as w:  # an empty folder is fine
        w.epsilon(0, 0.1)
    assert (tmp_path / "empty" / "metadata.yaml").is_file()
    with pytest.raises(BagError, match="cannot be negative"), BagWriter(tmp_path / "neg") as w:
        w.epsilon(-1, 0.1)


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "nope", "no such file or folder"),
    (lambda d: (d / "x.txt").write_text("hi") and d / "x.txt", "is not an .mcap file"),
    (lambda d: (d / "x.mcap").write_bytes(b"not mcap at all") and d / "x.mcap",
     "is not an MCAP file"),
    (lambda d: (d / "folder").mkdir() or d / "folder", "no metadata.yaml"),
])
def test_paths_without_a_bag_are_refused_by_name(tmp_path: Path, make, message: str) -> None:
    path = make(tmp_path)
    with pytest.raises(BagError, match=message):
        list(read_bag(path))
