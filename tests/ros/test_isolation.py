"""Two stacks on one machine never see each other: by ROS_DOMAIN_ID, or by namespace."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import next_domain_id

from pccl_agent.transports.ros import AgentRosInterface
from pccl_msgs_py.contract import JOINT_STATES_TOPIC, PAPER_INITIAL_POSE

SIM = ("pccl_sim_bridge.sim_node", "--ros-args", "-p", "mode:=kinematic",
       "-p", "idle_publish_hz:=0.0")


def connect(namespace: str = "") -> AgentRosInterface:
    ros = AgentRosInterface(namespace, arm_timeout_s=5.0, need_curriculum=False)
    ros.wait_for_graph(30.0)
    return ros


@pytest.mark.ros
def test_same_names_on_two_domains_stay_apart(ros_domain: int, node_processes,
                                              monkeypatch) -> None:
    other = next_domain_id()
    node_processes.start(*SIM)  # on ros_domain
    node_processes.start(*SIM, env={"ROS_DOMAIN_ID": str(other)})
    for domain in (ros_domain, other):
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        ros = connect()
        try:
            ros.spin_until(lambda: False, 2.0)  # let discovery settle: a leak would show up
            assert ros.node.count_publishers(JOINT_STATES_TOPIC) == 1
            state = ros.arm.reset()
            np.testing.assert_allclose(state.joint_positions, PAPER_INITIAL_POSE)
        finally:
            ros.close()


@pytest.mark.ros
def test_namespaces_host_two_arms_in_one_domain(ros_domain: int, node_processes) -> None:
    node_processes.start(*SIM, "-r", "__ns:=/left")
    node_processes.start(*SIM, "-r", "__ns:=/right")
    left, right = connect("/left"), connect("/right")
    try:
        assert left.node.count_publishers(JOINT_STATES_TOPIC) == 1
        left.arm.reset()
        right.arm.reset()
        moved = left.arm.step(np.full(6, 0.2))
        np.testing.assert_allclose(moved.joint_positions, np.asarray(PAPER_INITIAL_POSE) + 0.2)
        still = right.arm.step(np.zeros(6))
        np.testing.assert_allclose(still.joint_positions, PAPER_INITIAL_POSE)
    finally:
        left.close()
        right.close()
