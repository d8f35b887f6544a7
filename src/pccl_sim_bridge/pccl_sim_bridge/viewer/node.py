"""The viewer's ROS side: subscriptions to the contract topics, nothing published.

A subscriber only, so it can watch the simulated and the real arm alike, beside a running
``train`` or ``serve``, and never be part of the lockstep: ``joint_states`` and
``pccl/ee_pose`` are taken best-effort (a reliable publisher serves a best-effort subscriber,
and the arm never waits for the viewer), and the page redraws the newest state at most 30
times a second however fast the arm steps.
"""

from __future__ import annotations

import contextlib
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pccl_msgs_py.contract import (
    EE_POSE_TOPIC,
    EPSILON_TOPIC,
    GOAL_TOPIC,
    JOINT_STATES_TOPIC,
    REACH_RESULT_TOPIC,
    ContractError,
)
from pccl_msgs_py.conversions import joint_positions_from_msg, pose_from_msg
from pccl_msgs_py.qos import LATCHED_QOS, SENSOR_QOS, STATUS_QOS
from pccl_sim_bridge.viewer.display import ArmDisplay

REDRAW_S = 1 / 30
"""Newest joint state to the page at most this often."""


class ViewerNode(Node):
    """Feeds an ``ArmDisplay`` from the contract topics in ``namespace``."""

    def __init__(self, display: ArmDisplay, namespace: str = "", **node_kwargs: Any) -> None:
        super().__init__("viewer", namespace=namespace, **node_kwargs)
        self.display = display
        self._joints: Any = None
        self._tool: Any = None
        self._pending = False
        self._last_draw = 0.0
        self._warned: set[str] = set()
        self._epsilon_heard = False  # serve publishes none: its results carry the value
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joints, SENSOR_QOS)
        self.create_subscription(PoseStamped, EE_POSE_TOPIC, self._on_tool, SENSOR_QOS)
        self.create_subscription(PoseStamped, GOAL_TOPIC, self._on_goal, STATUS_QOS)
        self.create_subscription(Float64, EPSILON_TOPIC, self._on_epsilon, LATCHED_QOS)
        self.create_subscription(DiagnosticStatus, REACH_RESULT_TOPIC, self._on_result,
                                 STATUS_QOS)

    def redraw_if_due(self) -> None:
        """Draw the newest joint state if one came since the last picture and it is time."""
        now = time.monotonic()
        if self._pending and now - self._last_draw >= REDRAW_S:
            self._pending, self._last_draw = False, now
            self.display.show_joints(self._joints, self._tool)

    def _refused(self, topic: str, exc: ContractError) -> None:
        if topic not in self._warned:  # once per topic: a bad publisher would flood the log
            self._warned.add(topic)
            self.get_logger().warning(f"ignoring a message on {topic}: {exc}")

    def _on_joints(self, msg: JointState) -> None:
        try:
            self._joints = joint_positions_from_msg(msg)
        except ContractError as exc:
            self._refused(JOINT_STATES_TOPIC, exc)
            return
        self._pending = True

    def _on_tool(self, msg: PoseStamped) -> None:
        try:
            self._tool = pose_from_msg(msg, what=EE_POSE_TOPIC)
        except ContractError as exc:
            self._refused(EE_POSE_TOPIC, exc)

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            self.display.show_goal(*pose_from_msg(msg, what=GOAL_TOPIC))
        except ContractError as exc:
            self._refused(GOAL_TOPIC, exc)

    def _on_epsilon(self, msg: Float64) -> None:
        self._epsilon_heard = True
        self.display.show_epsilon(float(msg.data))

    def _on_result(self, msg: DiagnosticStatus) -> None:
        level = msg.level if isinstance(msg.level, int) else int.from_bytes(msg.level, "little")
        values = {kv.key: kv.value for kv in msg.values}
        self.display.show_result(level, msg.message, values)
        if not self._epsilon_heard:
            with contextlib.suppress(KeyError, ValueError):  # a result without a number
                self.display.show_epsilon(float(values["epsilon"]))
