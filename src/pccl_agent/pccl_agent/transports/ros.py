"""The agent's side of the ROS graph: ``Arm`` and ``EpsilonSource`` over the contract.

Two nodes in one thread: "pccl_agent" with one EventsExecutor (reset service, curriculum,
serve's goals; GOTCHAS: the EventsExecutor deadlocks when spun from a background thread
while another thread publishes) and "pccl_agent_lockstep", which no executor spins: the
per-step topics, taken directly (``pccl_agent.transports.lockstep``). Every wait is bounded and a
timeout names the silent topic or service.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import rclpy
from std_msgs.msg import Float64MultiArray, Int64
from std_srvs.srv import Trigger

from pccl_agent.transports.lockstep import DEFAULT_BUSY_POLL_S, LockstepChannel
from pccl_msgs_py import contract
from pccl_msgs_py.arm import ArmState, ArmTimeoutError
from pccl_msgs_py.contract import ContractError
from pccl_msgs_py.qos import LATCHED_QOS
from pccl_msgs_py.spinning import make_executor, spin_until

logger = logging.getLogger(__name__)

DISCOVERY_TIMEOUT_S = 30.0
"""How long to wait for the arm and the curriculum to appear on the graph."""


class AgentRosInterface:
    """Owns the agent node; exposes ``arm`` (an Arm) and ``epsilon_source``."""

    def __init__(self, namespace: str = "", arm_timeout_s: float = 10.0,
                 curriculum_timeout_s: float = 10.0, need_curriculum: bool = True,
                 ros_args: list[str] | None = None, recovery_timeout_s: float = 0.0,
                 busy_poll_s: float = DEFAULT_BUSY_POLL_S,
                 spin_while_stepping: bool = False) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=["pccl_agent", *(ros_args or [])], context=self.context)
        self.node = rclpy.create_node("pccl_agent", namespace=namespace, context=self.context)
        self.executor = make_executor(self.node, context=self.context)
        self.arm = RosArm(self, arm_timeout_s, busy_poll_s, spin_while_stepping)
        self.epsilon_source = (RosEpsilonSource(self, curriculum_timeout_s, recovery_timeout_s)
                               if need_curriculum else None)

    def wait_for_graph(self, timeout_s: float = DISCOVERY_TIMEOUT_S) -> None:
        """Block until the arm (and curriculum) are matched; raise naming what is missing."""
        self.arm.wait_for_arm(timeout_s)
        if self.epsilon_source is not None:
            self.epsilon_source.wait_for_curriculum(timeout_s)

    def spin_until(self, done, timeout_s: float) -> bool:
        return spin_until(self.executor, done, timeout_s)

    def close(self) -> None:
        try:
            self.executor.shutdown()
        finally:
            self.arm.close()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)


class RosArm:
    """``Arm`` over ``pccl/joint_increment`` -> ``joint_states`` + ``pccl/ee_pose``.

    The three lockstep topics (and ``pccl/arm_status``, for refusals) go through a
    ``LockstepChannel``: serialized bytes taken directly, off the executor (see
    ``pccl_agent.transports.lockstep`` for the measured why). With ``spin_while_waiting`` the main
    executor is spun once right after each command is sent and then whenever the answer
    is slower than the busy poll, so other callbacks (serve's goals) fire mid-reach however
    fast the arm answers; training leaves it off and waits on the channel alone.
    """

    def __init__(self, ros: AgentRosInterface, timeout_s: float,
                 busy_poll_s: float = DEFAULT_BUSY_POLL_S,
                 spin_while_waiting: bool = False) -> None:
        self.ros = ros
        self.timeout_s = timeout_s
        self._spin = (lambda slice_s: ros.executor.spin_once(timeout_sec=min(slice_s, 0.001))
                      ) if spin_while_waiting else None
        self.channel = LockstepChannel(ros.context, ros.node.get_namespace(), busy_poll_s,
                                       self._spin)
        self._reset_client = ros.node.create_client(Trigger, contract.RESET_SERVICE)
        self._last_stamp_ns = 0
        self.before_retry = None  # callable run before each recovery try

    # -- discovery -------------------------------------------------------------------
    def wait_for_arm(self, timeout_s: float) -> None:
        node = self.ros.node
        ok = self.ros.spin_until(
            lambda: self.channel.command_pub.get_subscription_count() > 0
            and node.count_publishers(contract.JOINT_STATES_TOPIC) > 0
            and node.count_publishers(contract.EE_POSE_TOPIC) > 0
            and self._reset_client.service_is_ready(), timeout_s)
        if not ok:
            missing = [name for name, present in (
                (f"subscriber of {contract.JOINT_INCREMENT_TOPIC}",
                 self.channel.command_pub.get_subscription_count() > 0),
                (f"publisher of {contract.JOINT_STATES_TOPIC}",
                 node.count_publishers(contract.JOINT_STATES_TOPIC) > 0),
                (f"publisher of {contract.EE_POSE_TOPIC}",
                 node.count_publishers(contract.EE_POSE_TOPIC) > 0),
                (f"service {contract.RESET_SERVICE}", self._reset_client.service_is_ready()),
            ) if not present]
            raise ArmTimeoutError(f"no arm node after {timeout_s:.0f} s: missing {missing} "
                                  f"(namespace '{node.get_namespace()}')")

    # -- the Arm interface -------------------------------------------------------------
    def reset(self) -> ArmState:
        """Call ``pccl/reset``; the answer is the first state the arm publishes after it.

        The arm stamps its own messages (reset, idle) monotonically above everything it
        published before, so any joint state + pose pair newer than the newest stamp seen
        before the call describes the arm after the reset.
        """
        channel = self.channel
        channel.drain()
        before = channel.latest_stamp_ns
        channel.forget()
        future = self._reset_client.call_async(Trigger.Request())
        if not self.ros.spin_until(future.done, self.timeout_s):
            self._reset_client.remove_pending_request(future)
            raise ArmTimeoutError(f"arm did not answer {contract.RESET_SERVICE} within "
                                  f"{self.timeout_s:.1f} s")
        response = future.result()
        if not response.success:
            raise RuntimeError(f"arm refused reset: {response.message}")

        def fresh() -> int | None:
            stamps = [s for s in channel.joints if s > before and s in channel.poses]
            return min(stamps) if stamps else None

        if not channel.wait_until(lambda: fresh() is not None, self.timeout_s):
            raise ArmTimeoutError(f"arm reset but published no {contract.JOINT_STATES_TOPIC} + "
                                  f"{contract.EE_POSE_TOPIC} within {self.timeout_s:.1f} s")
        stamp = fresh()
        position, quat = channel.poses[stamp]
        return ArmState(channel.joints[stamp], position, quat, stamp)

    def step(self, increment: np.ndarray) -> ArmState:
        stamp_ns = max(time.time_ns(), self._last_stamp_ns + 1)
        self._last_stamp_ns = stamp_ns
        channel = self.channel
        channel.forget()
        channel.send(stamp_ns, increment)
        if self._spin is not None:  # one pass while the arm moves, however fast it answers
            self._spin(0.0)
        joints, poses, refused = channel.joints, channel.poses, channel.refused
        answered = channel.wait_until(
            lambda: (stamp_ns in joints and stamp_ns in poses) or stamp_ns in refused,
            self.timeout_s)
        if stamp_ns in refused:
            raise ContractError(f"arm refused the command: {refused.pop(stamp_ns)}")
        if not answered:
            silent = [t for t, got in ((contract.JOINT_STATES_TOPIC, stamp_ns in joints),
                                       (contract.EE_POSE_TOPIC, stamp_ns in poses))
                      if not got]
            raise ArmTimeoutError(f"arm did not answer step {stamp_ns} within "
                                  f"{self.timeout_s:.1f} s: silent {silent}")
        position, quat = poses[stamp_ns]
        return ArmState(joints[stamp_ns], position, quat, stamp_ns)

    def wait_until_ready(self, timeout_s: float) -> None:
        """Wait for a silent arm to come back: rediscovered AND answering a reset.

        Discovery alone is not proof (a killed node's endpoints linger until their DDS
        lease expires), so each try ends with a real reset. ``before_retry`` (set by whoever
        supervises the arm process) runs before every try, e.g. to restart a dead node.
        """
        deadline = time.monotonic() + timeout_s
        last: Exception | None = None
        while time.monotonic() < deadline:
            if self.before_retry is not None:
                self.before_retry()
            try:
                self.wait_for_arm(max(0.5, deadline - time.monotonic()))
                self.reset()
                return
            except ArmTimeoutError as exc:
                last = exc
        raise ArmTimeoutError(f"arm still silent after waiting {timeout_s:.0f} s: {last}")

    def close(self) -> None:
        """Release the lockstep node (the interface owns the main one)."""
        self.channel.close()


class RosEpsilonSource:
    """Announces each epoch on ``pccl/epoch`` and waits for the curriculum's epsilon."""

    def __init__(self, ros: AgentRosInterface, timeout_s: float,
                 recovery_timeout_s: float = 0.0) -> None:
        self.ros = ros
        self.timeout_s = timeout_s
        self.recovery_timeout_s = recovery_timeout_s
        self.before_retry = None  # callable run before each recovery try
        self._epoch_pub = ros.node.create_publisher(Int64, contract.EPOCH_TOPIC, LATCHED_QOS)
        self._success_pub = ros.node.create_publisher(
            Float64MultiArray, contract.TRAIN_SUCCESS_TOPIC, LATCHED_QOS)
        ros.node.create_subscription(Float64MultiArray, contract.CURRICULUM_TOPIC,
                                     self._on_curriculum, LATCHED_QOS)
        self._received: dict[int, float] = {}

    def _on_curriculum(self, msg: Float64MultiArray) -> None:
        if len(msg.data) == 2 and np.all(np.isfinite(msg.data)):
            self._received[int(msg.data[0])] = float(msg.data[1])

    def wait_for_curriculum(self, timeout_s: float) -> None:
        node = self.ros.node
        if not self.ros.spin_until(
                lambda: self._epoch_pub.get_subscription_count() > 0
                and node.count_publishers(contract.CURRICULUM_TOPIC) > 0, timeout_s):
            raise ArmTimeoutError(f"no curriculum node after {timeout_s:.0f} s: nobody "
                                  f"subscribes {contract.EPOCH_TOPIC} or publishes "
                                  f"{contract.CURRICULUM_TOPIC}")

    def epsilon_for(self, epoch: int, successes: list[float] | None = None) -> float:
        """Announce ``epoch`` and return the epsilon the curriculum node publishes for it.

        ``successes`` (training success of the earlier epochs) is latched on
        ``pccl/train_success`` first, for an adaptive curriculum.

        Never a stale value: only a ``[epoch, epsilon]`` pair for this very epoch counts.
        If the node is silent, wait up to ``recovery_timeout_s`` for it to come back (the
        epoch topic is latched, so a restarted node answers without a new announcement).
        """
        self._received.pop(epoch, None)
        self._success_pub.publish(Float64MultiArray(data=[float(v) for v in successes or []]))
        self._epoch_pub.publish(Int64(data=int(epoch)))
        if not self.ros.spin_until(lambda: epoch in self._received, self.timeout_s):
            logger.warning("curriculum silent on %s for epoch %d; waiting up to %.0f s for it",
                           contract.CURRICULUM_TOPIC, epoch, self.recovery_timeout_s)
            deadline = time.monotonic() + self.recovery_timeout_s
            while epoch not in self._received and time.monotonic() < deadline:
                if self.before_retry is not None:
                    self.before_retry()
                self._epoch_pub.publish(Int64(data=int(epoch)))
                self.ros.spin_until(lambda: epoch in self._received,
                                    min(self.timeout_s, max(0.1, deadline - time.monotonic())))
            if epoch not in self._received:
                raise ArmTimeoutError(
                    f"curriculum did not publish epsilon for epoch {epoch} on "
                    f"{contract.CURRICULUM_TOPIC} within "
                    f"{self.timeout_s + self.recovery_timeout_s:.1f} s")
        epsilon = self._received[epoch]
        if not (np.isfinite(epsilon) and epsilon > 0):
            raise ContractError(f"curriculum sent an invalid epsilon {epsilon} for epoch {epoch}")
        return epsilon
