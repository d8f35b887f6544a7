"""LockstepChannel over DDS: commands go out as the contract's JointState, answers are kept
by stamp once they pass the contract's checks (malformed ones are dropped, never kept),
an arm's refusals are noted by the stamp they name, and every wait is bounded.

A peer node in the same process plays the arm (typed rclpy publishers and a subscription,
spun from this thread); the channel's own node is never spun, as in the agent."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from pccl_agent.transports.lockstep import BLOCKING_SLICE_S, LockstepChannel
from pccl_msgs_py import contract
from pccl_msgs_py.contract import JOINT_NAMES
from pccl_msgs_py.conversions import joint_state_msg, ns_to_stamp, pose_msg
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.spinning import make_executor, spin_until

pytestmark = pytest.mark.ros

TIMEOUT_S = 15.0
NAMESPACE = f"lockstep_{os.getpid()}"
"""The test's own namespace, so a concurrent session on the same domain cannot feed it."""
Q = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
P = np.array([0.3, 0.2, 0.5])
QUAT = np.array([0.0, 0.0, 0.0, 1.0])


class Peer:
    """The arm's side of the contract, on the channel's context."""

    def __init__(self, context) -> None:
        self.node = rclpy.create_node("lockstep_peer", namespace=NAMESPACE, context=context)
        self.joints = self.node.create_publisher(JointState, contract.JOINT_STATES_TOPIC,
                                                 LOCKSTEP_QOS)
        self.poses = self.node.create_publisher(PoseStamped, contract.EE_POSE_TOPIC,
                                                LOCKSTEP_QOS)
        self.status = self.node.create_publisher(DiagnosticStatus, contract.ARM_STATUS_TOPIC,
                                                 STATUS_QOS)
        self.commands: list[JointState] = []
        self.node.create_subscription(JointState, contract.JOINT_INCREMENT_TOPIC,
                                      self.commands.append, LOCKSTEP_QOS)
        self.executor = make_executor(self.node, context=context)

    def answer(self, stamp_ns: int, q: np.ndarray = Q) -> None:
        self.joints.publish(joint_state_msg(q, ns_to_stamp(stamp_ns)))
        self.poses.publish(pose_msg(P, QUAT, ns_to_stamp(stamp_ns)))

    def refuse(self, stamp: str, moved: str = "false", text: str = "refused") -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.WARN, message=text)
        status.values = [KeyValue(key="moved", value=moved), KeyValue(key="stamp_ns", value=stamp)]
        self.status.publish(status)


@pytest.fixture
def pair(ros_context) -> Iterator[tuple[LockstepChannel, Peer]]:
    channel = LockstepChannel(ros_context, namespace=NAMESPACE)
    peer = Peer(ros_context)
    matched = spin_until(peer.executor, lambda: (
        peer.joints.get_subscription_count() >= 1 and peer.poses.get_subscription_count() >= 1
        and peer.status.get_subscription_count() >= 1
        and channel.command_pub.get_subscription_count() >= 1), TIMEOUT_S)
    assert matched, "the channel and its peer never discovered each other"
    yield channel, peer
    peer.executor.shutdown()
    peer.node.destroy_node()
    channel.close()


def test_a_command_reaches_the_arm_as_the_contracts_joint_state(pair) -> None:
    channel, peer = pair
    increment = np.array([0.01, 0.02, -0.03, 0.0, 0.05, -0.06])
    channel.send(1_000_000_007, increment)
    assert spin_until(peer.executor, lambda: bool(peer.commands), TIMEOUT_S)
    (msg,) = peer.commands
    assert list(msg.name) == list(JOINT_NAMES)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 7)
    np.testing.assert_array_equal(msg.position, increment)


def test_answers_are_kept_by_stamp_until_forgotten(pair) -> None:
    channel, peer = pair
    peer.answer(5)
    peer.answer(9, Q + 1.0)
    assert channel.wait_until(lambda: {5, 9} <= set(channel.joints) & set(channel.poses),
                              TIMEOUT_S)
    np.testing.assert_array_equal(channel.joints[5], Q)
    np.testing.assert_array_equal(channel.joints[9], Q + 1.0)
    position, quat = channel.poses[9]
    np.testing.assert_array_equal(position, P)
    np.testing.assert_array_equal(quat, QUAT)
    assert channel.latest_stamp_ns == 9
    peer.answer(7)  # an older stamp arriving late does not move the newest back
    assert channel.wait_until(lambda: 7 in channel.joints, TIMEOUT_S)
    assert channel.latest_stamp_ns == 9
    channel.forget()
    assert channel.joints == {} and channel.poses == {} and channel.latest_stamp_ns == 9


def test_answers_in_another_joint_order_are_kept_in_the_contracts(pair) -> None:
    channel, peer = pair
    msg = joint_state_msg(Q, ns_to_stamp(3))
    msg.name, msg.position = list(reversed(JOINT_NAMES)), list(reversed(Q.tolist()))
    peer.joints.publish(msg)
    assert channel.wait_until(lambda: 3 in channel.joints, TIMEOUT_S)
    np.testing.assert_array_equal(channel.joints[3], Q)


def test_malformed_answers_are_dropped_not_kept(pair) -> None:
    channel, peer = pair
    bad_joints = joint_state_msg(Q, ns_to_stamp(11))
    bad_joints.name = [*JOINT_NAMES[:5], "gripper_joint"]
    peer.joints.publish(bad_joints)
    peer.poses.publish(pose_msg(P, QUAT, ns_to_stamp(11), frame_id="world"))
    peer.poses.publish(pose_msg(P, np.array([0.0, 0.0, 0.0, 2.0]), ns_to_stamp(12)))
    peer.answer(13)  # a good answer after them: everything before it was taken
    assert channel.wait_until(lambda: 13 in channel.joints and 13 in channel.poses,
                              TIMEOUT_S)
    assert set(channel.joints) == {13} and set(channel.poses) == {13}
    assert channel.latest_stamp_ns == 13


def test_a_refusal_is_noted_by_the_stamp_it_names(pair) -> None:
    channel, peer = pair
    peer.refuse("21", text="stale stamp")
    peer.refuse("22", moved="true")  # moved: not a refusal
    peer.refuse("not-a-stamp")  # about something else: ignored, no error
    peer.refuse("23", text="non-finite increment")
    assert channel.wait_until(lambda: 23 in channel.refused, TIMEOUT_S)
    assert channel.refused == {21: "stale stamp", 23: "non-finite increment"}
    channel.forget()
    assert 21 in channel.refused  # refusals outlive a new request


def test_a_wait_with_no_answer_ends_at_its_timeout(pair) -> None:
    channel, _ = pair
    start = time.perf_counter()
    assert not channel.wait_until(lambda: 99 in channel.joints, 0.3)
    assert 0.3 <= time.perf_counter() - start < 1.5
    start = time.perf_counter()
    assert channel.wait_until(lambda: True, TIMEOUT_S)  # already done: returns at once
    assert time.perf_counter() - start < 0.1


def test_a_blocked_wait_hands_its_slices_to_while_blocked(ros_context) -> None:
    slices: list[float] = []
    channel = LockstepChannel(ros_context, namespace=NAMESPACE, busy_poll_s=0.0,
                              while_blocked=lambda s: (slices.append(s), time.sleep(s)))
    assert not channel.wait_until(lambda: False, 0.2)
    assert slices and all(0 < s <= BLOCKING_SLICE_S for s in slices)
    assert sum(slices) == pytest.approx(0.2, abs=BLOCKING_SLICE_S)
    channel.close()


def test_a_shut_down_context_ends_the_wait(ros_context) -> None:
    channel = LockstepChannel(ros_context, namespace=NAMESPACE, busy_poll_s=0.0,
                              while_blocked=lambda s: rclpy.shutdown(context=ros_context))
    start = time.perf_counter()
    with pytest.raises(ExternalShutdownException):
        channel.wait_until(lambda: False, TIMEOUT_S)
    assert time.perf_counter() - start < 1.0
