"""``ur_bridge_node``: the arm node of the contract over a real UR5e.

It speaks exactly what ``sim_node`` speaks (``joint_states``, ``pccl/ee_pose``,
``pccl/joint_increment``, ``pccl/reset``, ``pccl/arm_status``; same types, QoS and stamps), so
the agent cannot tell the two apart, and drives the arm through the official
Universal_Robots_ROS2_Driver:

- reads the driver's ``joint_states`` (sensor_msgs/JointState, mapped by name, a
  ``joint_prefix`` stripped), ``io_and_status_controller/robot_program_running``
  (std_msgs/Bool, latched) and ``speed_scaling_state_broadcaster/speed_scaling``
  (std_msgs/Float64, percent 0-100);
- sends each step as one trajectory_msgs/JointTrajectory point to
  ``scaled_joint_trajectory_controller/joint_trajectory`` (controller name is a parameter), or,
  with ``command_interface: forward_position``, streams cubic-interpolated setpoints
  (std_msgs/Float64MultiArray) to ``forward_position_controller/commands`` at
  ``control_rate_hz``, advanced at the speed-scaling rate as the scaled controller does.

Namespacing: the driver also publishes ``joint_states``. The contract names are relative, so
run the bridge in a namespace (``--namespace /pccl_arm`` or ``-r __ns:=/pccl_arm``, as the
launch files do). It exits with code 2 if its contract ``joint_states`` resolves (namespace
and remaps applied) to the driver's topic, so the two can never publish on one topic. In the
root namespace a ``joint_states`` remap cannot separate them: the rule also matches the
driver's ``/joint_states`` (same name), so the bridge would listen to itself; that is refused
too. Remapping the contract topic works inside a namespace, or with the driver's topic moved
(``driver_namespace`` / ``driver_joint_states_topic``).

Lockstep without blocking the executor: waiting for the arm inside a callback would stall the
single-threaded EventsExecutor (no joint_states, no timers). So a command is a state machine:
the increment callback validates it, sends the trajectory and records a pending motion; the
driver's joint_states callback checks arrival (every joint within ``goal_tolerance``, velocity
below ``settle_velocity_tol``) and then publishes the answer; a timer at ``control_rate_hz``
advances the move's speed-scaled clock, streams forward_position setpoints, and runs the
timeout and the watchdog. ``pccl/reset`` is a std_srvs/Trigger answered once the arm is there:
its response is deferred (the callback returns a marker, the request header is kept and the
response sent on arrival), because the EventsExecutor runs no coroutine callbacks.

Contract semantics, the same code as sim_node's (``contract_server``):
- answers (``joint_states`` + ``pccl/ee_pose``, the Pinocchio FK of the measured joints) carry
  the command's stamp; reset and idle states carry the node's own stamps, above everything it
  published before;
- malformed commands (NaN/inf, wrong count, unknown or duplicate names, empty position) and
  stale or repeated stamps are refused: no motion, no answer, a warning and a
  DiagnosticStatus on ``pccl/arm_status`` with ``moved=false`` and the ``stamp_ns``;
- increments are cut to the per-step maximum and the target is clamped onto the joint limits
  (the bridge's tighter ones), reported with ``moved=true``.
Differences from the sim, all reported the same way:
- a target whose joint-space path takes tool0 out of the workspace box, or forearm, wrists or
  tool0 below the table clearance, is REFUSED (``moved=false``), never clamped; with
  ``joint_limit_policy: refuse`` so is a target beyond the joint limits (see
  ``ur_bridge_core`` for why joint limits clamp by default and the workspace never does);
- while ``robot_program_running`` is false (or unknown), speed scaling is below
  ``min_speed_scaling`` (always at 0), or the driver's state is stale, commands and resets are
  refused with that reason instead of hanging;
- one command at a time: a command arriving while a move executes is refused (``busy``);
- a move not within tolerance ``settle_timeout_s`` (robot time) after its duration, one still
  executing ``watchdog_timeout_s`` after the last command (the agent went silent), or one
  interrupted by the program stopping is ended: the bridge sends a stop (one trajectory point
  holding the current position; nothing while the program is not running) and answers with
  the measured state plus a warning ``moved=true`` ``reached=false``; the next step starts
  from the measured position. A reset that is refused or fails answers ``success=false``;
- dry_run: every check runs, the trajectory that would be sent is logged (not published),
  and the answer is the CURRENT measured joint state at once (program-running and speed
  scaling are not required, since nothing moves).

If the bridge dies mid-step the controller finishes that one (validated) point and holds:
nothing unchecked is ever in flight.

Run it as ``python -m pccl_sim_bridge.ur_bridge_node --namespace /pccl_arm --ros-args
--params-file config/ur_bridge.yaml`` (or ``ros2 run pccl_sim_bridge ur_bridge_node``);
``--help`` lists the parameters. On a real arm raise the agent's ``arm_timeout_s``: a reset
at the default 0.5 rad/s can take ~10 s.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    NUM_JOINTS,
    POSITION_LIMITS,
    ContractError,
)
from pccl_msgs_py.params import InvalidParameterError, declare_config, describe_config
from pccl_msgs_py.qos import LATCHED_QOS, LOCKSTEP_QOS, SENSOR_QOS
from pccl_msgs_py.spinning import run_node, spin_until
from pccl_sim_bridge.contract_server import (
    ArmContractServer,
    Command,
    ResetStart,
    StepVerdict,
    Verdict,
)
from pccl_sim_bridge.contract_server_node import ContractNodeMixin
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.ur_bridge_core import (
    DriverStatus,
    SafetyEnvelope,
    ScaledClock,
    StepPlan,
    UrBridgeConfig,
    Watchdog,
    arrived,
    check_joint_names,
    command_gate,
    cubic_setpoint,
    driver_topic,
    map_driver_vector,
    speed_fraction,
    wall_duration,
)

NODE_NAME = "ur_bridge_node"
PLAUSIBLE_MARGIN_RAD = 0.1
"""Driver joint readings this far beyond the UR5e's joint range are refused as implausible."""
MAX_TICK_PERIODS = 3.0
"""Most control periods one tick may advance a move's clock by (see ``_on_tick``)."""


class StartupError(RuntimeError):
    """The bridge must not start; the text says what is wrong. ``main`` exits with code 2."""


@dataclass
class Measured:
    """The driver's newest joint state, in JOINT_NAMES order."""

    position: np.ndarray
    velocity: np.ndarray | None
    effort: np.ndarray | None
    time: float  # monotonic s


@dataclass
class Motion:
    """A move the bridge commanded and has not answered yet."""

    kind: str  # "step" | "reset"
    start: np.ndarray
    target: np.ndarray
    clock: ScaledClock
    scaled: bool  # the clock runs at the speed-scaling rate
    started: float  # monotonic s
    stamp_ns: int = -1  # the step's command

    def describe(self) -> str:
        """The move as a refusal names it."""
        if self.kind == "step":
            return f"the step with stamp {self.stamp_ns} ns"
        return "the reset"


class UrBridgeNode(ContractNodeMixin, Node):
    """Serves the arm side of the contract from a UR5e behind the UR ROS 2 driver."""

    hardware_id = "ur5e"

    def __init__(self, namespace: str = "") -> None:
        super().__init__(NODE_NAME, namespace=namespace)
        self.config: UrBridgeConfig = declare_config(self, UrBridgeConfig)
        cfg = self.config
        self.kinematics = UR5eKinematics()
        self.envelope = SafetyEnvelope(cfg, self.kinematics, validate=False)  # validated above
        ns = cfg.driver_namespace
        self.driver_joint_states = driver_topic(ns, cfg.driver_joint_states_topic)
        self.program_topic = driver_topic(ns, f"{cfg.status_controller}/robot_program_running")
        self.scaling_topic = driver_topic(ns, cfg.speed_scaling_topic)
        if cfg.command_interface == "trajectory":
            self.command_topic = driver_topic(ns, f"{cfg.trajectory_controller}/joint_trajectory")
        else:
            self.command_topic = driver_topic(ns, f"{cfg.forward_controller}/commands")
        self._check_topic_collision()

        self._status = DriverStatus()
        self._measured: Measured | None = None
        self._driver_names: list[str] | None = None  # as first seen
        self._motion: Motion | None = None
        self._setpoint: np.ndarray | None = None  # last reached target: base of the next step
        now = time.monotonic()
        self._last_idle = now
        self._last_tick = now
        self._watchdog = Watchdog(cfg.watchdog_timeout_s, now)
        self.contract = ArmContractServer(
            self, self, self.kinematics, max_step=cfg.max_step, initial_pose=cfg.initial_pose,
            clock_ns=lambda: self.get_clock().now().nanoseconds, last_command_time=now)
        self._joint_names_out = [cfg.joint_prefix + n for n in JOINT_NAMES]

        self.create_subscription(JointState, self.driver_joint_states, self._on_driver_joints,
                                 SENSOR_QOS)
        self.create_subscription(Bool, self.program_topic, self._on_program_running, LATCHED_QOS)
        self.create_subscription(Float64, self.scaling_topic, self._on_speed_scaling, SENSOR_QOS)
        if cfg.command_interface == "trajectory":
            self._command_pub = self.create_publisher(JointTrajectory, self.command_topic,
                                                      LOCKSTEP_QOS)
        else:
            self._command_pub = self.create_publisher(Float64MultiArray, self.command_topic,
                                                      LOCKSTEP_QOS)

    # -- startup -------------------------------------------------------------------------
    def _check_topic_collision(self) -> None:
        mine = self.resolve_topic_name(JOINT_STATES_TOPIC)
        drivers = self.resolve_topic_name(self.driver_joint_states)
        if mine == drivers:
            raise StartupError(
                f"the contract topic '{JOINT_STATES_TOPIC}' resolves to '{mine}', the "
                f"driver's joint_states (node namespace '{self.get_namespace()}'): start the "
                "bridge in a namespace (--namespace /pccl_arm or --ros-args -r "
                "__ns:=/pccl_arm), so the two never share a topic")

    def wait_until_ready(self, executor) -> None:
        """Check the driver (UR joint names, a command subscriber), then open the contract.

        Raises StartupError naming what is missing or wrong."""
        cfg = self.config
        deadline = time.monotonic() + cfg.startup_timeout_s
        spin_until(executor, lambda: self._driver_names is not None, cfg.startup_timeout_s)
        if self._driver_names is None:
            raise StartupError(
                f"no joint_states from the driver on {self.driver_joint_states} within "
                f"{cfg.startup_timeout_s} s: is ur_robot_driver running (driver_namespace "
                f"'{cfg.driver_namespace}')?")
        reason = check_joint_names(self._driver_names, cfg.joint_prefix)
        if reason is not None:
            raise StartupError(f"refusing to drive this robot: {reason} (on "
                               f"{self.driver_joint_states})")
        if not cfg.dry_run:
            ok = spin_until(executor, lambda: self._command_pub.get_subscription_count() > 0,
                            max(0.0, deadline - time.monotonic()))
            if not ok:
                raise StartupError(
                    f"nobody subscribes {self.command_topic} after {cfg.startup_timeout_s} s: "
                    "is that controller loaded and active in the driver?")
        # The latched program state and the speed scaling follow within moments of matching;
        # without them every command is refused, so give them the rest of the startup time.
        spin_until(executor, lambda: (self._status.program_running is not None
                                      and self._status.speed_scaling is not None),
                   max(0.0, deadline - time.monotonic()))
        if self._status.program_running is None or self._status.speed_scaling is None:
            self.get_logger().warning(
                f"nothing on {self.program_topic} or {self.scaling_topic} yet: commands are "
                "refused until both arrive (is the io_and_status_controller active?)")
        self._open_contract()
        self._warn_if_outside()

    def _open_contract(self) -> None:
        cfg = self.config
        self.open_contract()
        self._last_tick = time.monotonic()
        self.create_timer(1.0 / cfg.control_rate_hz, self._on_tick)
        self.get_logger().info(
            f"UR bridge ready: driver joint_states {self.driver_joint_states}, commands -> "
            f"{self.command_topic}{' (DRY RUN: nothing is sent)' if cfg.dry_run else ''}, "
            f"contract under '{self.get_namespace()}', max_joint_speed {cfg.max_joint_speed} "
            f"rad/s, initial_pose {list(cfg.initial_pose)}")

    def _warn_if_outside(self) -> None:
        q = self._measured.position if self._measured is not None else None
        if q is None:
            return
        reason = self.envelope.limit_violation(q) or self.envelope.pose_violation(q)
        if reason is not None:
            self.get_logger().warning(
                f"the arm starts outside the bridge's safety envelope ({reason}): moves that "
                "leave the workspace are refused; jog it in with the teach pendant")

    # -- the driver's side -----------------------------------------------------------------
    def _on_driver_joints(self, msg: JointState) -> None:
        if not self.context.ok():  # shutting down: publishers are gone
            return
        names = list(msg.name)
        if self._driver_names is None:
            self._driver_names = names
        cfg = self.config
        try:
            position = map_driver_vector(names, msg.position, cfg.joint_prefix, "joint_states")
            velocity = map_driver_vector(names, msg.velocity, cfg.joint_prefix,
                                         "joint_states velocity")
            effort = map_driver_vector(names, msg.effort, cfg.joint_prefix,
                                       "joint_states effort")
        except ContractError as exc:
            self.get_logger().warning(f"ignoring the driver's joint_states: {exc}",
                                      throttle_duration_sec=5.0)
            return
        if position is None:
            return
        if np.any(position < POSITION_LIMITS[:, 0] - PLAUSIBLE_MARGIN_RAD) or np.any(
                position > POSITION_LIMITS[:, 1] + PLAUSIBLE_MARGIN_RAD):
            # Not a UR5e pose: trusting it would also make the path check unbounded.
            self.get_logger().warning(
                f"ignoring the driver's joint_states: {np.round(position, 3).tolist()} is "
                f"outside the UR5e's joint range", throttle_duration_sec=5.0)
            return
        now = time.monotonic()
        self._measured = Measured(position, velocity, effort, now)
        self._status.joint_state_time = now
        if self._motion is not None:
            self._check_arrival()

    def _on_program_running(self, msg: Bool) -> None:
        running = bool(msg.data)
        if running != self._status.program_running:
            # (one call site per severity: rclpy refuses to change it between calls)
            if running:
                self.get_logger().info("robot_program_running: true")
            else:
                self.get_logger().warning("robot_program_running: false (commands refused)")
        self._status.program_running = running
        if not running and self._motion is not None:
            self._finish(False, "the robot program stopped during the move "
                                "(robot_program_running went false)")

    def _on_speed_scaling(self, msg: Float64) -> None:
        value = float(msg.data)
        if not math.isfinite(value):
            return
        self._status.speed_scaling = value
        self._status.speed_scaling_time = time.monotonic()

    # -- ArmBackend: commands ----------------------------------------------------------------
    def command_received(self) -> None:
        """Any command shows the agent is alive: feed the watchdog."""
        self._watchdog.feed(time.monotonic())

    def plan_step(self, command: Command) -> StepVerdict:
        """Refuse while busy, while the driver's state forbids motion, or outside the envelope."""
        if self._motion is not None:
            return Verdict(refused=f"busy: {self._motion.describe()} is still executing "
                                   "(lockstep: one command at a time)")
        cfg = self.config
        reason = command_gate(self._status, time.monotonic(), cfg, need_motion=not cfg.dry_run)
        if reason is not None:
            return Verdict(refused=reason)
        measured = self._measured
        # The last reached target is the base of the next step (no drift from sensor noise)
        # unless the arm is no longer there (jogged from the pendant while the program was
        # stopped, pushed away, ...): then where it really is.
        use_setpoint = (not cfg.dry_run and self._setpoint is not None and float(
            np.max(np.abs(measured.position - self._setpoint))) <= cfg.goal_tolerance)
        base = self._setpoint if use_setpoint else measured.position
        return self.envelope.plan_step(base, measured.position, command.increment)

    def execute_step(self, command: Command, verdict: StepPlan) -> Measured | None:
        """Send the move (answered on arrival), or in a dry run answer the measured state."""
        measured = self._measured
        if self.config.dry_run:
            self._log_dry_run("step", measured.position, verdict.target)
            return measured
        self._start_motion("step", verdict.target, stamp_ns=command.stamp_ns)
        self._check_arrival()  # a (near-)zero increment is answered at once
        return None

    def begin_reset(self) -> ResetStart:
        """Refuse, answer at once (there already, or a dry run), or start the move."""
        now = time.monotonic()
        self._watchdog.feed(now)
        cfg = self.config
        if self._motion is not None and self._motion.kind == "reset":
            return ResetStart()  # answered with the reset already under way
        reason = command_gate(self._status, now, cfg, need_motion=not cfg.dry_run)
        if reason is not None:
            return ResetStart(refused=reason)
        measured = self._measured
        target = np.asarray(cfg.initial_pose, dtype=np.float64)
        unsafe = self.envelope.plan_reset(measured.position)
        if unsafe is not None:
            return ResetStart(refused=f"the move to the initial pose is unsafe: {unsafe}; bring "
                                      "the arm into the workspace with the teach pendant first")
        if self._motion is not None:  # a step: the reset supersedes it
            self._finish(False, "superseded by a pccl/reset request")
        self.contract.last_command_time = now
        if cfg.dry_run:
            self._log_dry_run("reset", measured.position, target)
            return ResetStart(reading=measured, message=(
                f"dry run: would move to the initial pose {list(cfg.initial_pose)}; the arm "
                "was not moved"))
        if arrived(measured.position, target, measured.velocity, cfg):
            self._setpoint = target
            return ResetStart(reading=measured)
        self._start_motion("reset", target)
        return ResetStart()

    # -- moves -------------------------------------------------------------------------------
    def _start_motion(self, kind: str, target: np.ndarray, stamp_ns: int = -1) -> None:
        cfg = self.config
        now = time.monotonic()
        start = self._measured.position.copy()
        duration = self.envelope.duration(start, target)
        scaled = True
        if cfg.command_interface == "trajectory" and not cfg.controller_applies_speed_scaling:
            duration = wall_duration(duration, self._status.speed_scaling)  # finite: gated
            scaled = False
        if cfg.command_interface == "trajectory":
            self._command_pub.publish(self._trajectory(target, duration))
        else:
            self._command_pub.publish(Float64MultiArray(data=[float(v) for v in start]))
        self._motion = Motion(kind, start, target, ScaledClock(duration), scaled, now,
                              stamp_ns)
        self.get_logger().debug(f"{kind}: {start.tolist()} -> {target.tolist()} in "
                                f"{duration:.3f} s")

    def _trajectory(self, target: np.ndarray, duration: float) -> JointTrajectory:
        """One point, zero end velocity: the controller runs a cubic from the current state."""
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in target]
        point.velocities = [0.0] * NUM_JOINTS
        total_ns = round(duration * 1e9)
        point.time_from_start = Duration(sec=total_ns // 1_000_000_000,
                                         nanosec=total_ns % 1_000_000_000)
        msg = JointTrajectory()
        msg.joint_names = list(self._joint_names_out)
        msg.points = [point]  # header.stamp 0: start now
        return msg

    def _on_tick(self) -> None:
        if not self.context.ok():  # shutting down: publishers are gone
            return
        now = time.monotonic()
        cfg = self.config
        # A stalled tick advances the move by at most a few periods: a streamed setpoint
        # never jumps, the stream slows down instead (and the timeouts only get later).
        dt = min(now - self._last_tick, MAX_TICK_PERIODS / cfg.control_rate_hz)
        self._last_tick = now
        motion = self._motion
        if motion is not None:
            fraction = speed_fraction(self._status.speed_scaling) if motion.scaled else 1.0
            motion.clock.advance(dt, fraction)
            if cfg.command_interface == "forward_position":
                setpoint = cubic_setpoint(motion.start, motion.target, motion.clock.fraction)
                self._command_pub.publish(Float64MultiArray(data=[float(v) for v in setpoint]))
            self._check_arrival()
            if self._motion is not motion:
                return
            if motion.kind == "step" and self._watchdog.expired(now):
                self._stop(f"watchdog: no command for {self._watchdog.silent_for(now):.2f} s "
                           f"(watchdog_timeout_s {cfg.watchdog_timeout_s} s) while the move was "
                           "executing")
            elif motion.clock.overdue(cfg.settle_timeout_s):
                self._stop(f"not within {cfg.goal_tolerance} rad of the target "
                           f"{cfg.settle_timeout_s} s after its {motion.clock.duration:.3f} s "
                           "move (robot time, at the driver's speed scaling)")
            elif motion.kind == "reset" and now - motion.started > cfg.reset_timeout_s:
                self._stop(f"the reset took longer than reset_timeout_s {cfg.reset_timeout_s} s")
            return
        if (cfg.idle_publish_hz > 0 and self.contract.idle_due(now)
                and now - self._last_idle >= 1.0 / cfg.idle_publish_hz
                and self._measured is not None
                and now - self._measured.time <= cfg.state_timeout_s):
            self._last_idle = now
            self.contract.publish_state(self.contract.own_stamp(), self._measured)

    def _check_arrival(self) -> None:
        motion, measured = self._motion, self._measured
        if motion is None or measured is None:
            return
        if self.config.command_interface == "forward_position" and motion.clock.fraction < 1.0:
            return  # the bridge is the interpolator: the arm rests where the stream ends
        if arrived(measured.position, motion.target, measured.velocity, self.config):
            self._finish(True)

    def _stop(self, reason: str) -> None:
        """Hold the current position (unless the program is not running), end the motion."""
        measured = self._measured
        if self._status.program_running and measured is not None:
            if self.config.command_interface == "trajectory":
                self._command_pub.publish(self._trajectory(measured.position,
                                                           self.config.stop_duration_s))
            else:
                self._command_pub.publish(
                    Float64MultiArray(data=[float(v) for v in measured.position]))
            self.get_logger().warning(f"stop sent (holding {measured.position.tolist()}): "
                                      f"{reason}")
        self._finish(False, f"{reason}; stopped at the current position")

    def _finish(self, reached: bool, reason: str = "") -> None:
        motion, self._motion = self._motion, None
        if motion is None:
            return
        measured = self._measured
        self._setpoint = motion.target.copy() if reached else measured.position.copy()
        if motion.kind == "step":
            self.contract.answer_step(motion.stamp_ns, measured, reached, reason)
        else:
            self.contract.finish_reset(reached, measured, reason)

    def _log_dry_run(self, kind: str, start: np.ndarray, target: np.ndarray) -> None:
        cfg = self.config
        duration = self.envelope.duration(start, target)
        if cfg.command_interface == "trajectory":
            what = (f"JointTrajectory to {self.command_topic}: joint_names "
                    f"{self._joint_names_out}, positions {np.round(target, 6).tolist()}, "
                    f"velocities 0, time_from_start {duration:.3f} s")
        else:
            what = (f"Float64MultiArray setpoints to {self.command_topic} at "
                    f"{cfg.control_rate_hz} Hz for {duration:.3f} s, ending at "
                    f"{np.round(target, 6).tolist()}")
        self.get_logger().info(f"dry run ({kind}): would send {what}; answering with the "
                               "current measured state")


def build_arg_parser() -> argparse.ArgumentParser:
    """The node's own flags (no abbreviations), its help listing every ROS parameter."""
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        allow_abbrev=False,
        description=describe_config(
            UrBridgeConfig, "Real UR5e arm node of the PCCL contract, over the Universal Robots "
            "ROS 2 driver (lockstep; exits 2 on a bad parameter or driver)."),
        epilog="Exit codes: 0 stopped by SIGINT/SIGTERM, 2 bad arguments, a bad parameter or "
               "no usable driver (docs/exit-codes.md).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--namespace", default="",
                        help="namespace of the contract topics, e.g. /pccl_arm (required unless "
                             "joint_states is remapped: the driver owns /joint_states)")
    return parser


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else args
    ros_args_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    cli = build_arg_parser().parse_args(argv[:ros_args_at])
    return run_node(NODE_NAME, argv[ros_args_at:], lambda: UrBridgeNode(namespace=cli.namespace),
                    (InvalidParameterError, StartupError),
                    before_spin=lambda node, executor: node.wait_until_ready(executor))


if __name__ == "__main__":
    sys.exit(main())
