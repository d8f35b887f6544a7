"""ContractNodeMixin over DDS: a node that mixes it in serves the contract's topics and
reset service from its ArmContractServer. Commands arrive as bytes and answers leave as the
standard JointState and PoseStamped under the command's stamp; a refusal and an
undecodable command are reported on pccl/arm_status; a reset that is under way keeps every
request waiting until the arm is there, then answers them all (DeferredResponses).

The arm here is a scripted backend in this process (no simulator); the client is a second
node on the same context, spun from this thread with the EventsExecutor."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pccl_msgs_py import contract
from pccl_msgs_py.contract import MAX_STEP_RAD, PAPER_INITIAL_POSE
from pccl_msgs_py.conversions import (
    increment_msg,
    joint_positions_from_msg,
    ns_to_stamp,
    pose_from_msg,
    stamp_to_ns,
)
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.spinning import make_executor, spin_until
from pccl_sim_bridge.contract_server import (
    ACCEPTED,
    ArmContractServer,
    ArmReading,
    ResetStart,
    Verdict,
)
from pccl_sim_bridge.contract_server_node import ContractNodeMixin, DeferredResponses
from pccl_sim_bridge.kinematics import UR5eKinematics

pytestmark = pytest.mark.ros

TIMEOUT_S = 15.0
NAMESPACE = f"contract_node_{os.getpid()}"
KIN = UR5eKinematics()
Q0 = np.array(PAPER_INITIAL_POSE)


class ScriptedArmNode(ContractNodeMixin, Node):
    """An arm node whose backend is a few lines: joints add the increment, stamps in
    ``refuse`` are refused as busy, and resets stay under way until the test ends them."""

    hardware_id = "ur5e_test"

    def __init__(self, context) -> None:
        super().__init__("scripted_arm", namespace=NAMESPACE, context=context)
        self.q = Q0.copy()
        self.refuse: set[int] = set()
        self.received = 0
        self.contract = ArmContractServer(self, self, KIN, max_step=MAX_STEP_RAD,
                                          initial_pose=PAPER_INITIAL_POSE,
                                          clock_ns=lambda: 1_000)
        self.open_contract()

    def command_received(self) -> None:
        self.received += 1

    def plan_step(self, command):
        return Verdict(refused="busy") if command.stamp_ns in self.refuse else ACCEPTED

    def execute_step(self, command, verdict):
        self.q = self.q + command.increment
        return ArmReading(self.q.copy(), np.zeros(6), np.ones(6))

    def begin_reset(self) -> ResetStart:
        return ResetStart()  # under way: finish_reset answers


class Client:
    def __init__(self, context) -> None:
        self.node = rclpy.create_node("contract_client", namespace=NAMESPACE, context=context)
        self.commands = self.node.create_publisher(JointState, contract.JOINT_INCREMENT_TOPIC,
                                                   LOCKSTEP_QOS)
        self.joints: list[JointState] = []
        self.poses: list[PoseStamped] = []
        self.status: list[DiagnosticStatus] = []
        self.node.create_subscription(JointState, contract.JOINT_STATES_TOPIC,
                                      self.joints.append, LOCKSTEP_QOS)
        self.node.create_subscription(PoseStamped, contract.EE_POSE_TOPIC,
                                      self.poses.append, LOCKSTEP_QOS)
        self.node.create_subscription(DiagnosticStatus, contract.ARM_STATUS_TOPIC,
                                      self.status.append, STATUS_QOS)
        self.reset = self.node.create_client(Trigger, contract.RESET_SERVICE)


@pytest.fixture
def graph(ros_context) -> Iterator[tuple[ScriptedArmNode, Client, object]]:
    arm = ScriptedArmNode(ros_context)
    client = Client(ros_context)
    executor = make_executor(arm, client.node, context=ros_context)
    ready = spin_until(executor, lambda: (
        client.commands.get_subscription_count() >= 1
        and arm._joint_pub.get_subscription_count() >= 1
        and arm._pose_pub.get_subscription_count() >= 1
        and arm._status_pub.get_subscription_count() >= 1
        and client.reset.service_is_ready()), TIMEOUT_S)
    assert ready, "the arm node and its client never discovered each other"
    yield arm, client, executor
    executor.shutdown()
    client.node.destroy_node()
    arm.destroy_node()


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_a_command_is_answered_under_its_stamp_with_the_fk_pose(graph) -> None:
    arm, client, executor = graph
    increment = np.array([0.01, -0.02, 0.03, 0.0, 0.01, -0.01])
    client.commands.publish(increment_msg(increment, ns_to_stamp(5_000)))
    assert spin_until(executor, lambda: client.joints and client.poses, TIMEOUT_S)
    (joints,), (pose,) = client.joints, client.poses
    assert stamp_to_ns(joints.header.stamp) == stamp_to_ns(pose.header.stamp) == 5_000
    np.testing.assert_allclose(joint_positions_from_msg(joints), Q0 + increment, atol=1e-15)
    np.testing.assert_array_equal(joints.velocity, np.zeros(6))
    np.testing.assert_array_equal(joints.effort, np.ones(6))
    position, quat = pose_from_msg(pose)
    fk = KIN.fk(Q0 + increment)
    np.testing.assert_allclose(position, fk.position, atol=1e-15)
    np.testing.assert_allclose(quat, fk.quat_xyzw, atol=1e-15)
    assert arm._last_stamp_ns == 5_000 and client.status == []


def test_refusals_are_reported_on_arm_status_and_never_answered(graph) -> None:
    arm, client, executor = graph
    arm.refuse.add(7_000)
    client.commands.publish(increment_msg(np.zeros(6), ns_to_stamp(7_000)))  # busy
    client.commands.publish(increment_msg(np.full(6, 0.01), ns_to_stamp(8_000)))  # accepted
    client.commands.publish(increment_msg(np.full(6, 0.01), ns_to_stamp(8_000)))  # repeated
    assert spin_until(executor, lambda: len(client.status) >= 2 and client.joints, TIMEOUT_S)
    spin_until(executor, lambda: False, 0.2)  # nothing more comes
    busy, stale = client.status
    assert busy.level == DiagnosticStatus.WARN and busy.hardware_id == "ur5e_test"
    assert busy.name == f"/{NAMESPACE}/scripted_arm"
    assert "busy" in busy.message and _values(busy) == {"stamp_ns": "7000", "moved": "false"}
    assert "stale or repeated stamp" in stale.message
    assert _values(stale) == {"stamp_ns": "8000", "moved": "false"}
    assert [stamp_to_ns(m.header.stamp) for m in client.joints] == [8_000]
    assert arm.received == 3


def test_an_undecodable_command_is_reported_with_stamp_minus_1(graph) -> None:
    arm, client, executor = graph
    client.commands.publish(b"\x00\x01\x00\x00\x07")  # CDR bytes of no JointState
    assert spin_until(executor, lambda: client.status, TIMEOUT_S)
    (status,) = client.status
    assert _values(status) == {"stamp_ns": "-1", "moved": "false"}
    assert client.joints == [] and arm.received == 1


def test_a_reset_under_way_answers_every_waiting_request_once_done(graph) -> None:
    arm, client, executor = graph
    first, second = client.reset.call_async(Trigger.Request()), \
        client.reset.call_async(Trigger.Request())
    assert spin_until(executor, lambda: len(arm._deferred.waiting) == 2, TIMEOUT_S)
    spin_until(executor, lambda: False, 0.2)
    assert not first.done() and not second.done()  # nothing answered before the arm is there
    reply = arm.contract.finish_reset(True, ArmReading(Q0))
    assert reply.success
    assert spin_until(executor, lambda: first.done() and second.done() and client.joints,
                      TIMEOUT_S)
    for fut in (first, second):
        assert fut.result().success and fut.result().message == f"at initial pose {Q0.tolist()}"
    assert arm._deferred.waiting == []
    assert stamp_to_ns(client.joints[-1].header.stamp) == 1_000  # the node's own stamp


class _FakeService:
    srv_type = Trigger

    def __init__(self) -> None:
        self.sent: list[tuple[object, object]] = []

    def send_response(self, response, header) -> None:
        self.sent.append((response, header))


def test_deferred_responses_keep_the_marker_and_forward_real_answers() -> None:
    service = _FakeService()
    deferred = DeferredResponses(service)
    service.send_response(deferred.marker, "h1")  # what the executor does after a callback
    service.send_response(deferred.marker, "h2")
    real = Trigger.Response(success=False, message="now")
    service.send_response(real, "h3")  # an answer given at once goes straight out
    assert deferred.waiting == ["h1", "h2"]
    late = Trigger.Response(success=True, message="done")
    assert deferred.respond_all(late) == 2
    assert deferred.respond_all(late) == 0  # each request is answered once
    sent = deferred._send.__self__.sent
    assert [(r.message, h) for r, h in sent] == [("now", "h3"), ("done", "h1"),
                                                 ("done", "h2")]
