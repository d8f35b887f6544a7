"""``sim_node``: the arm node of the contract over the MuJoCo UR5e.

Lockstep: each ``pccl/joint_increment`` command is validated, applied (clamped to the
per-step maximum and to the joint limits) and answered with a ``joint_states`` and a
``pccl/ee_pose`` message carrying the command's stamp. The three travel as serialized
bytes (``pccl_msgs_py.wire``): the same messages on the wire, without building rclpy
message objects on every step. A refused command (NaN/inf, wrong
count, unknown or duplicate names, a stamp not newer than the last accepted one) moves
nothing, gets no answer, and is reported once as a warning and on ``pccl/arm_status``.
"""

from __future__ import annotations

import argparse
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pccl_msgs_py import contract
from pccl_msgs_py.contract import ContractError
from pccl_msgs_py.conversions import command_increment_from_fields
from pccl_msgs_py.params import InvalidParameterError, declare_config, describe_config
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.spinning import run_node
from pccl_msgs_py.wire import decode_joint_state, encode_joint_state, encode_pose
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.simulator import SimConfig, StepReport, UR5eSim

IDLE_AFTER_S = 0.5
"""With no command for this long, the node publishes its state at ``idle_publish_hz``."""


class SimArmNode(Node):
    """Serves the arm side of the contract from a simulated UR5e."""

    def __init__(self, namespace: str = "", **node_kwargs) -> None:
        super().__init__("sim_node", namespace=namespace, **node_kwargs)
        self.config: SimConfig = declare_config(self, SimConfig, skip=("urdf_path",))
        idle_hz = self.declare_parameter(
            "idle_publish_hz", 10.0, ParameterDescriptor(dynamic_typing=True)).value
        if isinstance(idle_hz, bool) or not isinstance(idle_hz, (int, float)) or idle_hz < 0:
            raise InvalidParameterError(
                f"parameter 'idle_publish_hz' must be a number >= 0, got {idle_hz!r}")
        idle_hz = float(idle_hz)
        self.sim = UR5eSim(self.config)
        self.kinematics = UR5eKinematics()
        self._last_stamp_ns = -1  # newest accepted command
        self._last_published_ns = -1  # newest stamp on joint_states / pccl/ee_pose
        self._last_command_time = 0.0
        self._report = self.sim.reset()

        self._joint_pub = self.create_publisher(JointState, contract.JOINT_STATES_TOPIC,
                                                LOCKSTEP_QOS)
        self._pose_pub = self.create_publisher(PoseStamped, contract.EE_POSE_TOPIC, LOCKSTEP_QOS)
        self._status_pub = self.create_publisher(DiagnosticStatus, contract.ARM_STATUS_TOPIC,
                                                 STATUS_QOS)
        self.create_subscription(JointState, contract.JOINT_INCREMENT_TOPIC, self._on_increment,
                                 LOCKSTEP_QOS, raw=True)
        self.create_service(Trigger, contract.RESET_SERVICE, self._on_reset)
        if idle_hz > 0:
            self.create_timer(1.0 / idle_hz, self._on_idle_timer)
        self.get_logger().info(
            f"UR5e sim ready: mode={self.config.mode}, control_period={self.config.control_period}"
            f" s, initial_pose={list(self.config.initial_pose)}")

    # -- commands ----------------------------------------------------------------------
    def _on_increment(self, raw: bytes) -> None:
        try:
            command = decode_joint_state(raw)
        except ContractError as exc:
            self._refuse(-1, str(exc))
            return
        try:
            increment = command_increment_from_fields(command.names, command.position,
                                                      command.stamp_ns, self._last_stamp_ns)
        except ContractError as exc:
            self._refuse(command.stamp_ns, str(exc))
            return
        self._last_stamp_ns = command.stamp_ns
        self._last_command_time = time.monotonic()
        self._report = self.sim.step(increment)
        if self._report.step_clamped:
            self._warn(command.stamp_ns, f"increment {increment.tolist()} exceeds the per-step "
                       f"maximum {self.config.max_step:.4f} rad: clamped", clamped=True)
        self._publish_state(command.stamp_ns)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._report = self.sim.reset()
        self._publish_state(self._own_stamp())
        response.success = True
        response.message = f"at initial pose {list(self.config.initial_pose)}"
        return response

    def _on_idle_timer(self) -> None:
        if time.monotonic() - self._last_command_time >= IDLE_AFTER_S:
            self._publish_state(self._own_stamp())

    # -- answers -----------------------------------------------------------------------
    def _own_stamp(self) -> int:
        """A stamp (ns) for a state the node publishes unasked (reset, idle): above every
        stamp it published before, whatever the agent's clock, so "newer than the last one
        I saw" tells a client the state is fresh."""
        return max(self.get_clock().now().nanoseconds, self._last_published_ns + 1)

    def _publish_state(self, stamp_ns: int) -> None:
        self._last_published_ns = max(self._last_published_ns, stamp_ns)
        report: StepReport = self._report
        pose = self.kinematics.fk(report.position)
        self._joint_pub.publish(encode_joint_state(stamp_ns, report.position, report.velocity,
                                                   report.effort))
        self._pose_pub.publish(encode_pose(stamp_ns, pose.position, pose.quat_xyzw))

    def _refuse(self, stamp_ns: int, reason: str) -> None:
        self._warn(stamp_ns, f"command refused, arm not moved: {reason}", clamped=False)

    def _warn(self, stamp_ns: int, text: str, clamped: bool) -> None:
        self.get_logger().warning(text)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN,
                                  name=self.get_fully_qualified_name(), message=text,
                                  hardware_id="ur5e_sim")
        status.values = [KeyValue(key="stamp_ns", value=str(stamp_ns)),
                         KeyValue(key="moved", value="true" if clamped else "false")]
        self._status_pub.publish(status)


def build_arg_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sim_node",
        description=describe_config(SimConfig, "Simulated UR5e arm node (MuJoCo, lockstep).")
        + "\n  idle_publish_hz (default 10.0)"
        "\n      State rate while no command arrives (0 = off).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--namespace", default="",
                        help="namespace of the contract topics, e.g. /arm_left")
    return parser


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else args
    ros_args_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    cli = build_arg_parser().parse_args(argv[:ros_args_at])
    return run_node("sim_node", argv[ros_args_at:],
                    lambda: SimArmNode(namespace=cli.namespace), (InvalidParameterError,))


if __name__ == "__main__":
    sys.exit(main())
