"""serve --record-bag with the shipped policy and the grasp example client, over real DDS:
the recording holds every goal the client sent, the reach result of each, and the commands
and states in between, readable by rosbags after serve was stopped as a user stops it."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED

EXAMPLE = Path(__file__).parents[2] / "examples" / "grasp_client.py"


@pytest.mark.ros
def test_serve_records_goals_results_and_the_arm(ros_domain: int, node_processes,
                                                  tmp_path: Path) -> None:
    ns = f"/record_test_{os.getpid()}_{ros_domain}"
    bag = tmp_path / "serve-bag"
    serve = node_processes.start("pccl_agent.apps.serve", "--arm", "sim", "--arm-mode",
                                 "kinematic", "--max-steps", "20", "--log-dir", str(tmp_path),
                                 "--namespace", ns, "--record-bag", str(bag))
    client = subprocess.run(
        [sys.executable, str(EXAMPLE), "--count", "1", "--timeout", "30",
         "--discovery-timeout", "60", "--namespace", ns],
        capture_output=True, text=True, timeout=150)
    assert client.returncode == 0, client.stdout + client.stderr
    serve.terminate()
    assert serve.wait(timeout=30) == EXIT_INTERRUPTED
    _, err = serve.communicate(timeout=10)
    assert f"play it back with: viewer --bag {bag}" in err

    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        messages = [(c.topic, reader.deserialize(raw, c.msgtype))
                    for c, _, raw in reader.messages()]
    assert topics[f"{ns}/joint_states"] == "sensor_msgs/msg/JointState"
    assert topics[f"{ns}/pccl/ee_pose"] == "geometry_msgs/msg/PoseStamped"
    counts = Counter(topic.removeprefix(ns) for topic, _ in messages)
    results = [m for topic, m in messages if topic.endswith("/pccl/reach_result")]
    # the client's two grasp poses (its warm-up goals, if any, are results too)
    assert counts["/pccl/goal"] == len(results) >= 2
    assert counts["/pccl/epsilon"] == 1
    # every policy step is a command; a zero command (serve asking where the arm is before a
    # reach) is recorded too, as it went over the contract
    moves = [m for topic, m in messages if topic.endswith("/pccl/joint_increment")
             and any(v != 0.0 for v in m.position)]
    assert len(moves) == sum(int({kv.key: kv.value for kv in r.values}["steps"])
                             for r in results)
    assert counts["/joint_states"] == counts["/pccl/ee_pose"] >= counts["/pccl/joint_increment"]
