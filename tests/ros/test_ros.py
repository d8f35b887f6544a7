"""The agent's ROS transport (AgentRosInterface, RosArm, RosEpsilonSource) over DDS against
a scripted arm and curriculum: steps answered under their own stamps, refusals and
silences raised as errors naming what failed, a reset answered by the first fresh state,
only the epsilon of the announced epoch accepted, and every wait bounded.

The peers live in a second rclpy Context spun by a background thread of this process
(their own executor, used from that thread only), so the agent's waits see a live graph."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int64
from std_srvs.srv import Trigger

from pccl_agent.transports.ros import AgentRosInterface
from pccl_msgs_py import contract
from pccl_msgs_py.arm import ArmTimeoutError
from pccl_msgs_py.contract import PAPER_INITIAL_POSE, ContractError
from pccl_msgs_py.conversions import (
    increment_from_msg,
    joint_state_msg,
    ns_to_stamp,
    pose_msg,
    stamp_to_ns,
)
from pccl_msgs_py.qos import LATCHED_QOS, LOCKSTEP_QOS, STATUS_QOS

pytestmark = pytest.mark.ros

NAMESPACE = f"/agent_ros_{os.getpid()}"
"""The test's own namespace, so a concurrent session on the same domain cannot feed it."""
DISCOVERY_S = 15.0
ANSWER_S = 2.0
Q0 = np.array(PAPER_INITIAL_POSE)
POSE = (np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0]))


class Peers:
    """A scripted arm and curriculum in their own Context, spun by a thread."""

    def __init__(self, arm: bool = True, curriculum: bool = True) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("peers", namespace=NAMESPACE, context=self.context)
        self.q = Q0.copy()
        self.refuse: set[int] = set()  # stamps answered by a refusal on arm_status
        self.silent: set[int] = set()  # stamps never answered
        self.refuse_reset = False
        self.commands: list[int] = []
        self.published = 0
        self.epsilons: dict[int, float] = {}
        self.stale_first = False  # publish an older epoch's pair before the asked one
        self.successes: list[list[float]] = []
        if arm:
            self.joints = self.node.create_publisher(JointState, contract.JOINT_STATES_TOPIC,
                                                     LOCKSTEP_QOS)
            self.poses = self.node.create_publisher(PoseStamped, contract.EE_POSE_TOPIC,
                                                    LOCKSTEP_QOS)
            self.status = self.node.create_publisher(DiagnosticStatus,
                                                     contract.ARM_STATUS_TOPIC, STATUS_QOS)
            self.node.create_subscription(JointState, contract.JOINT_INCREMENT_TOPIC,
                                          self._on_command, LOCKSTEP_QOS)
            self.node.create_service(Trigger, contract.RESET_SERVICE, self._on_reset)
        if curriculum:
            self.curriculum = self.node.create_publisher(
                Float64MultiArray, contract.CURRICULUM_TOPIC, LATCHED_QOS)
            self.node.create_subscription(Int64, contract.EPOCH_TOPIC, self._on_epoch,
                                          LATCHED_QOS)
            self.node.create_subscription(Float64MultiArray, contract.TRAIN_SUCCESS_TOPIC,
                                          lambda m: self.successes.append(list(m.data)),
                                          LATCHED_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def _publish(self, stamp_ns: int) -> None:
        self.published = max(self.published, stamp_ns)
        self.joints.publish(joint_state_msg(self.q, ns_to_stamp(stamp_ns)))
        self.poses.publish(pose_msg(*POSE, ns_to_stamp(stamp_ns)))

    def _on_command(self, msg: JointState) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        self.commands.append(stamp)
        if stamp in self.refuse:
            status = DiagnosticStatus(level=DiagnosticStatus.WARN, message="busy")
            status.values = [KeyValue(key="stamp_ns", value=str(stamp)),
                             KeyValue(key="moved", value="false")]
            self.status.publish(status)
        elif stamp not in self.silent:
            self.q = self.q + increment_from_msg(msg)
            self._publish(stamp)

    def _on_reset(self, request, response):
        if self.refuse_reset:
            response.success, response.message = False, "protective stop"
            return response
        self.q = Q0.copy()
        self._publish(max(time.time_ns(), self.published + 1))
        response.success, response.message = True, "at initial pose"
        return response

    def _on_epoch(self, msg: Int64) -> None:
        epoch = int(msg.data)
        if epoch not in self.epsilons:
            return  # a silent curriculum for this epoch
        if self.stale_first:
            self.curriculum.publish(Float64MultiArray(data=[float(epoch - 1), 0.5]))
        self.curriculum.publish(Float64MultiArray(data=[float(epoch), self.epsilons[epoch]]))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def connected(ros_domain: int) -> Iterator[tuple[AgentRosInterface, Peers]]:
    peers = Peers()
    ros = AgentRosInterface(NAMESPACE, arm_timeout_s=ANSWER_S, curriculum_timeout_s=ANSWER_S)
    try:
        ros.wait_for_graph(DISCOVERY_S)
        # The agent's wait sees the arm's endpoints on the graph; the arm's publishers may
        # match the agent a moment later, and what they publish before that is lost (GOTCHAS).
        deadline = time.monotonic() + DISCOVERY_S
        while not all(pub.get_subscription_count() > 0 for pub in
                      (peers.joints, peers.poses, peers.status, peers.curriculum)):
            assert time.monotonic() < deadline, "the peers never matched the agent"
            time.sleep(0.01)
        yield ros, peers
    finally:
        ros.close()
        peers.close()


def test_without_an_arm_the_wait_names_everything_missing(ros_domain: int) -> None:
    ros = AgentRosInterface(NAMESPACE, need_curriculum=False)
    try:
        start = time.monotonic()
        with pytest.raises(ArmTimeoutError, match="no arm node after 1 s") as info:
            ros.wait_for_graph(1.0)
        assert time.monotonic() - start < 5.0
        for missing in ("subscriber of pccl/joint_increment", "publisher of joint_states",
                        "publisher of pccl/ee_pose", "service pccl/reset"):
            assert missing in str(info.value)
        assert f"namespace '{NAMESPACE}'" in str(info.value)
    finally:
        ros.close()


def test_without_a_curriculum_the_wait_says_so(ros_domain: int) -> None:
    peers = Peers(curriculum=False)
    ros = AgentRosInterface(NAMESPACE)
    try:
        with pytest.raises(ArmTimeoutError, match="no curriculum node after 1 s"):
            ros.wait_for_graph(1.0)  # the arm is there; its discovery is not the question
    finally:
        ros.close()
        peers.close()


def test_a_step_is_answered_under_its_own_stamp(connected) -> None:
    ros, peers = connected
    ros.arm.reset()
    increment = np.array([0.01, -0.02, 0.03, 0.0, 0.0, 0.05])
    state = ros.arm.step(increment)
    assert state.stamp_ns == peers.commands[-1]
    np.testing.assert_allclose(state.joint_positions, Q0 + increment, atol=1e-15)
    np.testing.assert_array_equal(state.ee_position, POSE[0])
    again = ros.arm.step(np.zeros(6))
    assert again.stamp_ns > state.stamp_ns


def test_stamps_rise_even_when_the_clock_does_not(connected,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    ros, _ = connected
    ros.arm.reset()
    monkeypatch.setattr(time, "time_ns", lambda: 5)  # a clock that stands still (or jumps back)
    stamps = [ros.arm.step(np.zeros(6)).stamp_ns for _ in range(3)]
    assert stamps[1] == stamps[0] + 1 and stamps[2] == stamps[1] + 1


def _pin_next_stamp(ros: AgentRosInterface) -> int:
    """Make the arm's next step stamp predictable: 1 ns above a last stamp set ahead of the
    clock (a step is stamped max(now, last + 1))."""
    ros.arm._last_stamp_ns = time.time_ns() + 1_000_000_000_000
    return ros.arm._last_stamp_ns + 1


def test_a_refused_step_raises_the_arms_reason(connected) -> None:
    ros, peers = connected
    ros.arm.reset()
    stamp = _pin_next_stamp(ros)
    peers.refuse.add(stamp)
    with pytest.raises(ContractError, match="arm refused the command: busy"):
        ros.arm.step(np.zeros(6))
    assert peers.commands[-1] == stamp
    assert stamp not in ros.arm.channel.refused  # taken, not left for a later step
    assert ros.arm.step(np.zeros(6)).stamp_ns == stamp + 1  # the next step is answered


def test_an_unanswered_step_times_out_naming_the_silent_topics(connected) -> None:
    ros, peers = connected
    ros.arm.reset()
    peers.silent.add(_pin_next_stamp(ros))
    start = time.monotonic()
    with pytest.raises(ArmTimeoutError, match=r"silent \['joint_states', 'pccl/ee_pose'\]"):
        ros.arm.step(np.zeros(6))
    assert ANSWER_S <= time.monotonic() - start < ANSWER_S + 3.0


def test_a_reset_is_answered_by_the_first_state_after_it(connected) -> None:
    ros, peers = connected
    ros.arm.reset()
    ros.arm.step(np.full(6, 0.1))
    state = ros.arm.reset()
    np.testing.assert_allclose(state.joint_positions, Q0, atol=1e-15)  # not the moved state
    assert state.stamp_ns == peers.published
    peers.refuse_reset = True
    with pytest.raises(RuntimeError, match="arm refused reset: protective stop"):
        ros.arm.reset()


def test_wait_until_ready_runs_before_retry_and_ends_with_a_reset(connected) -> None:
    ros, peers = connected
    tries: list[int] = []
    ros.arm.before_retry = lambda: tries.append(1)
    ros.arm.wait_until_ready(DISCOVERY_S)
    assert tries == [1] and peers.published > 0


def test_only_the_announced_epochs_epsilon_counts(connected) -> None:
    ros, peers = connected
    peers.epsilons = {3: 0.12, 4: 0.11}
    peers.stale_first = True  # [epoch - 1, 0.5] arrives first and must be ignored
    assert ros.epsilon_source.epsilon_for(3, successes=[0.2, 0.4]) == 0.12
    assert ros.epsilon_source.epsilon_for(4) == 0.11
    assert ros.spin_until(lambda: [0.2, 0.4] in peers.successes, ANSWER_S)


def test_an_invalid_or_missing_epsilon_is_an_error(connected) -> None:
    ros, peers = connected
    peers.epsilons = {1: 0.0}
    with pytest.raises(ContractError, match=r"invalid epsilon 0\.0 for epoch 1"):
        ros.epsilon_source.epsilon_for(1)
    start = time.monotonic()
    with pytest.raises(ArmTimeoutError, match="did not publish epsilon for epoch 2"):
        ros.epsilon_source.epsilon_for(2)  # never answered; no recovery time
    assert time.monotonic() - start < ANSWER_S + 3.0
