"""The agent's lockstep I/O: each step's command out, its two answers in, off the executor.

Per training step the agent waits for the arm's answer ~2.3 million times in the paper's
protocol, so how it waits is the ROS transport's main cost. Measured against sim_node here
(docs/benchmarks.md, "ROS lockstep"): dispatching the answers through the EventsExecutor
cost ~0.1 ms per step more than taking them from the subscriptions directly, and a blocking
wait left the work after it ~1.5x slower than on a warm core (the idle vCPU is descheduled).
So the lockstep topics live on a node of their own that no executor spins; their messages
are taken as serialized bytes (``pccl_msgs_py.wire``) while the channel polls for up to
``busy_poll_s``, then blocks on a wait set in short slices (or, for ``serve``, spins the
main executor so goal callbacks keep firing while the arm moves).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from sensor_msgs.msg import JointState

from pccl_msgs_py import contract
from pccl_msgs_py.contract import ContractError, order_by_name
from pccl_msgs_py.conversions import pose_from_values
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.wire import decode_joint_state, decode_pose, encode_joint_state

BLOCKING_SLICE_S = 0.05
"""Longest single blocking wait, so a shut-down context is noticed within this."""

DEFAULT_BUSY_POLL_S = 0.002
"""Poll this long before blocking: a sim_node answer takes ~0.3-0.5 ms here, a real arm's
a control period (then the poll costs at most this much CPU per step)."""


class LockstepChannel:
    """Publisher of ``pccl/joint_increment``; reader of ``joint_states``, ``pccl/ee_pose`` and
    ``pccl/arm_status``, keeping what a pending request can still use, by stamp."""

    def __init__(self, context: Context, namespace: str = "",
                 busy_poll_s: float = DEFAULT_BUSY_POLL_S,
                 while_blocked: Callable[[float], None] | None = None) -> None:
        self.context = context
        self.busy_poll_s = busy_poll_s
        self.while_blocked = while_blocked  # None: block on the wait set
        self.node = rclpy.create_node("pccl_agent_lockstep", namespace=namespace,
                                      context=context)
        self.command_pub = self.node.create_publisher(
            JointState, contract.JOINT_INCREMENT_TOPIC, LOCKSTEP_QOS)
        never_called = lambda _msg: None  # noqa: E731 - messages are taken, not dispatched
        self._joint_sub = self.node.create_subscription(
            JointState, contract.JOINT_STATES_TOPIC, never_called, LOCKSTEP_QOS, raw=True)
        self._pose_sub = self.node.create_subscription(
            PoseStamped, contract.EE_POSE_TOPIC, never_called, LOCKSTEP_QOS, raw=True)
        self._status_sub = self.node.create_subscription(
            DiagnosticStatus, contract.ARM_STATUS_TOPIC, never_called, STATUS_QOS)
        # rclpy has no public wait set; wait_for_message uses this same one.
        self._wait_set = _rclpy.WaitSet(3, 0, 0, 0, 0, 0, context.handle)
        self.joints: dict[int, np.ndarray] = {}
        self.poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.refused: dict[int, str] = {}
        self.latest_stamp_ns = -1  # newest joint state ever taken

    def send(self, stamp_ns: int, increment: np.ndarray) -> None:
        self.command_pub.publish(encode_joint_state(stamp_ns, increment))

    def forget(self) -> None:
        """Drop every kept answer (a new request is about to be made)."""
        self.joints.clear()
        self.poses.clear()

    # -- taking ------------------------------------------------------------------------
    def drain(self) -> None:
        """Take everything waiting on the three subscriptions."""
        while (taken := self._joint_sub.handle.take_message(JointState, True)) is not None:
            self._keep_joints(taken[0])
        while (taken := self._pose_sub.handle.take_message(PoseStamped, True)) is not None:
            self._keep_pose(taken[0])
        while (taken := self._status_sub.handle.take_message(DiagnosticStatus,
                                                              False)) is not None:
            self._keep_status(taken[0])

    def _keep_joints(self, raw: bytes) -> None:
        try:
            fields = decode_joint_state(raw)
            self.joints[fields.stamp_ns] = order_by_name(fields.names, fields.position,
                                                         contract.JOINT_STATES_TOPIC)
        except ContractError as exc:
            self.node.get_logger().warning(f"ignoring malformed joint_states: {exc}")
            return
        self.latest_stamp_ns = max(self.latest_stamp_ns, fields.stamp_ns)

    def _keep_pose(self, raw: bytes) -> None:
        try:
            fields = decode_pose(raw)
            self.poses[fields.stamp_ns] = pose_from_values(fields.frame_id, fields.values,
                                                           what=contract.EE_POSE_TOPIC)
        except ContractError as exc:
            self.node.get_logger().warning(f"ignoring malformed pccl/ee_pose: {exc}")

    def _keep_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        if values.get("moved") == "false" and "stamp_ns" in values:
            with contextlib.suppress(ValueError):  # not a stamp: not about our commands
                self.refused[int(values["stamp_ns"])] = msg.message

    # -- waiting -----------------------------------------------------------------------
    def wait_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Take messages until ``done()`` or ``timeout_s``; returns ``done()``."""
        start = time.perf_counter()
        deadline = start + timeout_s
        while True:
            self.drain()
            if done():
                return True
            now = time.perf_counter()
            if now >= deadline:
                return False
            if now - start < self.busy_poll_s:
                continue
            if not self.context.ok():
                raise ExternalShutdownException()
            slice_s = min(BLOCKING_SLICE_S, deadline - now)
            if self.while_blocked is not None:
                self.while_blocked(slice_s)
            else:
                self._block(slice_s)

    def _block(self, timeout_s: float) -> None:
        wait_set = self._wait_set
        wait_set.clear_entities()
        for sub in (self._joint_sub, self._pose_sub, self._status_sub):
            wait_set.add_subscription(sub.handle)
        wait_set.wait(int(timeout_s * 1e9))

    def close(self) -> None:
        self.node.destroy_node()
