"""A stand-in for the Universal_Robots_ROS2_Driver side of ``ur_bridge_node``'s interface.

Plays what the bridge sees of the real driver, with the driver's topic names, types and QoS:

- ``joint_states`` (sensor_msgs/JointState, reliable) at ``publish_rate_hz``, names in a
  non-UR order on purpose (the bridge must map by name), with velocities and efforts;
- ``<status_controller>/robot_program_running`` (std_msgs/Bool, reliable + transient local,
  published on change, as the driver's io_and_status_controller does);
- ``speed_scaling_state_broadcaster/speed_scaling`` (std_msgs/Float64, percent 0-100) at
  ``publish_rate_hz``;
- it follows the LAST point of each trajectory_msgs/JointTrajectory received on
  ``<trajectory_controller>/joint_trajectory`` linearly over that point's time_from_start,
  starting from where it is, with progress advanced at the speed-scaling rate (as the scaled
  controller does: at 0 % it stands still); a new trajectory replaces the old one;
- positions on ``<forward_controller>/commands`` (std_msgs/Float64MultiArray, UR joint order)
  are followed at the UR5e's pi rad/s;
- while the program is not running it ignores commands (they are still recorded).

Parameters ``program_running``, ``speed_scaling`` and ``tracking_offset`` (rad added to every
trajectory goal: an arm that stops short, e.g. blocked) can be changed while it runs (also with
``set_program_running`` / ``set_speed_scaling``); ``joint_names`` replaces the published names
(to play a robot that is not a UR arm). Everything received is kept in ``trajectories`` and
``forward_commands`` for tests to inspect, and each trajectory it follows in ``moves``
(``Move``: when it arrived, from where, to which goal, over how long, and when the goal was
reached): facts to test timing against instead of the test's own wall clock. A move's progress
counts from the moment its trajectory arrived, never from before, and a tick advances it by at
most 0.1 s, so under load the fake arm can only be slower than commanded, never faster.

Run it alone: ``python tests/fake_ur_driver.py --ros-args -p speed_scaling:=50.0``, or import
``FakeUrDriver`` and add it to a test's executor (its timer only runs while that is spun).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from pccl_msgs_py.contract import JOINT_NAMES, MAX_JOINT_VELOCITY, NUM_JOINTS

DRIVER_ORDER = ("shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                "wrist_3_joint", "shoulder_pan_joint")
"""Published order: deliberately not JOINT_NAMES order."""
ROS_INITIAL_POSITIONS = (0.0, -1.57, 0.0, -1.57, 0.0, 0.0)
"""ur_description's initial_positions.yaml (JOINT_NAMES order): where mock hardware starts."""

DRIVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_DRIVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _duration_s(duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


@dataclass
class Move:
    """One trajectory the fake followed (JOINT_NAMES order, monotonic seconds)."""

    received: float
    start: np.ndarray  # where the arm was when it arrived
    goal: np.ndarray  # its last point, tracking_offset added
    duration: float  # that point's time_from_start (robot time)
    reached: float | None = None  # when the arm got there; None while moving or if cut off


class FakeUrDriver(Node):
    """The driver's topics over a perfect, rate-limited arm."""

    def __init__(self, namespace: str = "", context=None, **params: object) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        super().__init__("fake_ur_driver", namespace=namespace, context=context,
                         parameter_overrides=overrides)
        self.declare_parameter("joint_names", list(DRIVER_ORDER))
        self.declare_parameter("joint_prefix", "")
        self.declare_parameter("initial_positions", list(ROS_INITIAL_POSITIONS))
        self.declare_parameter("publish_rate_hz", 200.0)
        self.declare_parameter("program_running", True)
        self.declare_parameter("speed_scaling", 100.0)
        self.declare_parameter("tracking_offset", 0.0)
        self.declare_parameter("trajectory_controller", "scaled_joint_trajectory_controller")
        self.declare_parameter("forward_controller", "forward_position_controller")
        self.declare_parameter("status_controller", "io_and_status_controller")
        gp = self.get_parameter
        self.joint_names = list(gp("joint_names").value)
        self.prefix = str(gp("joint_prefix").value)
        self.q = np.array(gp("initial_positions").value, dtype=np.float64)
        if self.q.shape != (NUM_JOINTS,):
            raise ValueError("initial_positions must have 6 values (UR joint order)")
        self.program_running = bool(gp("program_running").value)
        self.speed_scaling = float(gp("speed_scaling").value)
        self.tracking_offset = float(gp("tracking_offset").value)
        rate = float(gp("publish_rate_hz").value)

        # the move being followed: start -> goal over `duration` robot-seconds
        self._start = self.q.copy()
        self._goal = self.q.copy()
        self._duration = 0.0
        self._progress = 0.0
        self._velocity = np.zeros(NUM_JOINTS)
        self._last_tick = time.monotonic()
        self.trajectories: list[tuple[float, JointTrajectory]] = []
        self.forward_commands: list[tuple[float, list[float]]] = []
        self.moves: list[Move] = []
        self._move: Move | None = None  # the one being followed

        traj = gp("trajectory_controller").value
        fwd = gp("forward_controller").value
        status = gp("status_controller").value
        self._joint_pub = self.create_publisher(JointState, "joint_states", DRIVER_QOS)
        self._scaling_pub = self.create_publisher(
            Float64, "speed_scaling_state_broadcaster/speed_scaling", DRIVER_QOS)
        self._program_pub = self.create_publisher(Bool, f"{status}/robot_program_running",
                                                  LATCHED_DRIVER_QOS)
        self.create_subscription(JointTrajectory, f"{traj}/joint_trajectory",
                                 self._on_trajectory, DRIVER_QOS)
        self.create_subscription(Float64MultiArray, f"{fwd}/commands", self._on_forward,
                                 DRIVER_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._program_pub.publish(Bool(data=self.program_running))
        self.create_timer(1.0 / rate, self._on_tick)

    # -- test controls ---------------------------------------------------------------------
    def set_program_running(self, running: bool) -> None:
        self.set_parameters([Parameter("program_running", value=bool(running))])

    def set_speed_scaling(self, percent: float) -> None:
        self.set_parameters([Parameter("speed_scaling", value=float(percent))])

    @property
    def position(self) -> np.ndarray:
        """Current joint angles (6,) in JOINT_NAMES order."""
        return self.q.copy()

    @property
    def moving(self) -> bool:
        return self._progress < self._duration

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "program_running":
                running = bool(p.value)
                if running != self.program_running:
                    self.program_running = running
                    if not running:  # the robot stops where it is
                        self._hold()
                    self._program_pub.publish(Bool(data=running))
            elif p.name == "speed_scaling":
                self.speed_scaling = float(p.value)
            elif p.name == "tracking_offset":
                self.tracking_offset = float(p.value)
        return SetParametersResult(successful=True)

    # -- commands ----------------------------------------------------------------------------
    def _hold(self) -> None:
        self._start = self.q.copy()
        self._goal = self.q.copy()
        self._duration = self._progress = 0.0
        self._move = None

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        now = time.monotonic()
        self.trajectories.append((now, msg))
        if not self.program_running:
            self.get_logger().warning("program not running: trajectory ignored")
            return
        if not msg.points:
            self._hold()
            return
        names = [n[len(self.prefix):] if n.startswith(self.prefix) else n
                 for n in msg.joint_names]
        point = msg.points[-1]
        if sorted(names) != sorted(JOINT_NAMES) or len(point.positions) != NUM_JOINTS:
            self.get_logger().error(f"trajectory rejected: joints {list(msg.joint_names)}")
            return
        goal = np.array([point.positions[names.index(n)] for n in JOINT_NAMES])
        goal += self.tracking_offset
        self._start = self.q.copy()
        self._goal = goal
        self._duration = _duration_s(point.time_from_start)
        self._progress = 0.0
        self._last_tick = now  # the move's clock starts now, not at the previous tick
        self._move = Move(now, self._start.copy(), goal.copy(), self._duration)
        self.moves.append(self._move)
        if self._duration <= 0:
            self.q = goal.copy()
            self._move.reached = now

    def _on_forward(self, msg: Float64MultiArray) -> None:
        self.forward_commands.append((time.monotonic(), list(msg.data)))
        if not self.program_running or len(msg.data) != NUM_JOINTS:
            return
        goal = np.array(msg.data, dtype=np.float64)
        self._move = None
        self._start = self.q.copy()
        self._goal = goal
        self._duration = float(np.max(np.abs(goal - self.q) / MAX_JOINT_VELOCITY))
        self._progress = 0.0
        if self._duration <= 0:
            self.q = goal.copy()

    # -- the arm and the topics --------------------------------------------------------------
    def _on_tick(self) -> None:
        now = time.monotonic()
        dt, self._last_tick = min(now - self._last_tick, 0.1), now
        self._velocity = np.zeros(NUM_JOINTS)
        if self.program_running and self._progress < self._duration:
            fraction = min(1.0, max(0.0, self.speed_scaling / 100.0))
            self._progress = min(self._duration, self._progress + dt * fraction)
            s = self._progress / self._duration
            self.q = self._start + (self._goal - self._start) * s
            if s < 1.0:
                self._velocity = (self._goal - self._start) / self._duration * fraction
            else:
                self.q = self._goal.copy()
                if self._move is not None:
                    self._move.reached = now
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(self.joint_names)
        if sorted(msg.name) == sorted(self.prefix + n for n in JOINT_NAMES):
            index = [JOINT_NAMES.index(n[len(self.prefix):]) for n in msg.name]
            msg.position = [float(self.q[i]) for i in index]
            msg.velocity = [float(self._velocity[i]) for i in index]
            msg.effort = [0.0] * NUM_JOINTS
        else:  # not a UR arm: publish something of the right length
            msg.position = [float(self.q[i % NUM_JOINTS]) for i in range(len(msg.name))]
        self._joint_pub.publish(msg)
        scaling = self.speed_scaling if math.isfinite(self.speed_scaling) else 0.0
        self._scaling_pub.publish(Float64(data=float(scaling)))


def main(args: list[str] | None = None) -> int:
    from pccl_msgs_py.spinning import make_executor, spin_until_shutdown

    rclpy.init(args=sys.argv if args is None else args)
    node = FakeUrDriver()
    try:
        spin_until_shutdown(make_executor(node))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
