"""``sim_node``: the arm node of the contract over the MuJoCo UR5e.

Lockstep: each ``pccl/joint_increment`` command is validated, cut to the per-step maximum,
applied (the simulator clamps the target onto the joint limits) and answered with a
``joint_states`` and a ``pccl/ee_pose`` message carrying the command's stamp. A refused
command (NaN/inf, wrong count, unknown or duplicate names, a stamp not newer than the last
accepted one) moves nothing, gets no answer, and is reported once as a warning and on
``pccl/arm_status``. All of that is ``contract_server``, shared with ``ur_bridge_node``; what
is the sim's own is the backend below: a step is one ``UR5eSim.step``, a reset is at once.
"""

from __future__ import annotations

import argparse
import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from pccl_msgs_py.params import InvalidParameterError, declare_config, describe_config
from pccl_msgs_py.spinning import run_node
from pccl_sim_bridge.contract_server import (
    ACCEPTED,
    ArmContractServer,
    Command,
    ResetStart,
    StepVerdict,
)
from pccl_sim_bridge.contract_server_node import ContractNodeMixin
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig
from pccl_sim_bridge.simulator import StepReport, UR5eSim


class SimArmNode(ContractNodeMixin, Node):
    """Serves the arm side of the contract from a simulated UR5e."""

    hardware_id = "ur5e_sim"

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
        self._report: StepReport = self.sim.reset()
        self.contract = ArmContractServer(
            self, self, self.kinematics, max_step=self.config.max_step,
            initial_pose=self.config.initial_pose,
            clock_ns=lambda: self.get_clock().now().nanoseconds)
        self.open_contract()
        if idle_hz > 0:
            self.create_timer(1.0 / idle_hz, self._on_idle_timer)
        self.get_logger().info(
            f"UR5e sim ready: mode={self.config.mode}, control_period={self.config.control_period}"
            f" s, initial_pose={list(self.config.initial_pose)}")

    # -- ArmBackend --------------------------------------------------------------------------
    def command_received(self) -> None:
        """A simulator has no watchdog: nothing to do."""

    def plan_step(self, command: Command) -> StepVerdict:
        """Every valid command is applied: the simulator clamps onto the joint limits."""
        return ACCEPTED

    def execute_step(self, command: Command, verdict: StepVerdict) -> StepReport:
        """One simulator step; its report answers the command."""
        self._report = self.sim.step(command.increment)
        return self._report

    def begin_reset(self) -> ResetStart:
        """The simulated arm is at the initial pose at once."""
        self._report = self.sim.reset()
        return ResetStart(reading=self._report)

    # -- idle --------------------------------------------------------------------------------
    def _on_idle_timer(self) -> None:
        if self.contract.idle_due():
            self.contract.publish_state(self.contract.own_stamp(), self._report)


def build_arg_parser() -> argparse.ArgumentParser:
    """The node's own flags (no abbreviations), its help listing every ROS parameter."""
    parser = argparse.ArgumentParser(
        prog="sim_node",
        allow_abbrev=False,
        description=describe_config(SimConfig, "Simulated UR5e arm node (MuJoCo, lockstep).")
        + "\n  idle_publish_hz (default 10.0)"
        "\n      State rate while no command arrives (0 = off).",
        epilog="Exit codes: 0 stopped by SIGINT/SIGTERM, 2 bad arguments or a bad parameter "
               "(docs/exit-codes.md).",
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
