"""The curriculum node: turns the epoch the agent announces into the epsilon it must train at.

A thin adapter over ``pccl_curriculum.schedules``: one ROS parameter per ``ScheduleConfig``
field (declared by the shared ``pccl_msgs_py.params.declare_config``), read once at startup.
For each epoch ``k`` received on ``pccl/epoch`` (std_msgs/Int64, latched by the agent) it
publishes, both latched:

- ``pccl/curriculum`` (std_msgs/Float64MultiArray) ``data = [k, eps(k)]``, first, so the agent
  can check that its epsilon belongs to the epoch it announced;
- ``pccl/epsilon`` (std_msgs/Float64) ``eps(k)``, the fixed contract.

With ``kind: adaptive`` the epsilon of epoch ``k`` depends on the training success of epochs
0..k-1, which the agent latches on ``pccl/train_success`` before announcing ``k``; the node
answers once it holds that history (the two topics may arrive in either order).

Nothing is published before the first epoch arrives: the agent always announces one, and a
value for a guessed epoch could be taken for the real one. Because the agent latches its epoch,
a restarted curriculum node receives the current epoch at once and re-publishes its epsilon.

Run it as ``python -m pccl_curriculum.curriculum_node --ros-args -p kind:=power -p e0:=0.25``
(or ``ros2 run pccl_curriculum curriculum_node`` on a ROS install); ``--help`` lists the
parameters.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import fields

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64, Float64MultiArray, Int64, MultiArrayDimension

from pccl_curriculum.schedules import KINDS, ScheduleConfig, epsilon_at
from pccl_msgs_py.contract import (
    CURRICULUM_LAYOUT_LABEL,
    CURRICULUM_TOPIC,
    EPOCH_TOPIC,
    EPSILON_TOPIC,
    TRAIN_SUCCESS_TOPIC,
)
from pccl_msgs_py.exit_codes import EXIT_OK, EXIT_USAGE
from pccl_msgs_py.params import InvalidParameterError, declare_config, describe_config
from pccl_msgs_py.qos import LATCHED_QOS
from pccl_msgs_py.spinning import make_executor, spin_until_shutdown

NODE_NAME = "curriculum_node"
INFO_EVERY_EPOCHS = 100
"""Epochs between info-level log lines (every epoch is logged at debug level)."""


class CurriculumConfigError(RuntimeError):
    """The node's parameters do not form a valid ScheduleConfig; the node did not start."""


class CurriculumNode(Node):
    """Publishes eps(epoch) on ``pccl/epsilon`` and ``[epoch, eps]`` on ``pccl/curriculum``."""

    def __init__(self, **kwargs: object) -> None:
        """Read and validate the parameters, then create the latched publishers and subscriber.

        Raises:
            CurriculumConfigError: a parameter is invalid; the error is logged (naming the
                parameter) and the node destroyed, so it never runs on a bad schedule.
        """
        super().__init__(NODE_NAME, **kwargs)
        try:
            # The schedule is fixed for a run: parameters are read here, once, never re-read.
            self._config = declare_config(self, ScheduleConfig)
        except InvalidParameterError as exc:  # its text names the parameter
            self.get_logger().error(f"refusing to start: {exc}")
            self.destroy_node()
            raise CurriculumConfigError(str(exc)) from exc
        self._warn_unknown_overrides()
        self._last_epoch: int | None = None
        self._successes: list[float] = []  # training success of epochs 0..n-1 (adaptive)
        self._pending_epoch: int | None = None  # announced before its history arrived
        self._curriculum_pub = self.create_publisher(
            Float64MultiArray, CURRICULUM_TOPIC, LATCHED_QOS
        )
        self._epsilon_pub = self.create_publisher(Float64, EPSILON_TOPIC, LATCHED_QOS)
        self._epoch_sub = self.create_subscription(Int64, EPOCH_TOPIC, self._on_epoch, LATCHED_QOS)
        self._success_sub = self.create_subscription(
            Float64MultiArray, TRAIN_SUCCESS_TOPIC, self._on_successes, LATCHED_QOS)
        self.get_logger().info(f"schedule {self._config}; waiting for epochs on {EPOCH_TOPIC}")

    @property
    def config(self) -> ScheduleConfig:
        """The validated schedule this node publishes."""
        return self._config

    def _warn_unknown_overrides(self) -> None:
        """Warn about ``-p`` overrides no parameter uses: a typo (``alhpa``) is otherwise silent.

        A warning, not an error: a shared ``/**`` param file may carry other nodes' names.
        rclpy has no public accessor for the overrides, hence the private attribute.
        """
        overrides = getattr(self, "_parameter_overrides", {}) or {}
        declared = {name for name in overrides if self.has_parameter(name)}
        unknown = sorted(
            n for n in overrides if n not in declared and not n.startswith("qos_overrides.")
        )
        if unknown:
            known = [f.name for f in fields(ScheduleConfig)]
            self.get_logger().warning(f"ignoring unknown parameters {unknown}; known: {known}")

    def _on_epoch(self, msg: Int64) -> None:
        """Publish eps(k) for epoch ``k``: pair first, then the plain epsilon.

        A repeated epoch is re-published (idempotent: the agent may re-announce after a
        reconnect); a negative one is refused with a warning and changes nothing.
        """
        epoch = int(msg.data)
        if epoch < 0:
            self.get_logger().warning(f"ignoring negative epoch {epoch} on {EPOCH_TOPIC}")
            return
        if self._config.kind == "adaptive" and len(self._successes) < epoch:
            self._pending_epoch = epoch  # answered when the history arrives
            return
        self._publish(epoch)

    def _on_successes(self, msg: Float64MultiArray) -> None:
        """Keep the latest success history; answer an epoch that was waiting for it."""
        data = [float(v) for v in msg.data]
        if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in data):
            self.get_logger().warning(f"ignoring a {TRAIN_SUCCESS_TOPIC} message with values "
                                      "outside [0, 1]")
            return
        self._successes = data
        pending = self._pending_epoch
        if pending is not None and len(data) >= pending:
            self._pending_epoch = None
            self._publish(pending)

    def _publish(self, epoch: int) -> None:
        epsilon = epsilon_at(self._config, epoch, self._successes)
        pair = Float64MultiArray()
        pair.layout.dim = [MultiArrayDimension(label=CURRICULUM_LAYOUT_LABEL, size=2, stride=2)]
        pair.data = [float(epoch), epsilon]
        self._curriculum_pub.publish(pair)
        self._epsilon_pub.publish(Float64(data=epsilon))
        text = f"epoch {epoch}: epsilon {epsilon:.6g}"
        if self._last_epoch is None or epoch % INFO_EVERY_EPOCHS == 0:
            self.get_logger().info(text)
        else:
            self.get_logger().debug(text + (" (repeated)" if epoch == self._last_epoch else ""))
        self._last_epoch = epoch


def format_help(prog: str = "python -m pccl_curriculum.curriculum_node") -> str:
    """Return the ``--help`` text: usage, topics and every parameter with its default."""
    lines = [
        f"usage: {prog} [-h] [--ros-args -p NAME:=VALUE ... | --params-file FILE]",
        "",
        describe_config(ScheduleConfig, "PCCL curriculum node: the precision schedule."),
        "",
        f"For each epoch received on {EPOCH_TOPIC} (std_msgs/Int64) it publishes, latched:",
        f"  {CURRICULUM_TOPIC}  std_msgs/Float64MultiArray [epoch, epsilon]",
        f"  {EPSILON_TOPIC}     std_msgs/Float64 epsilon",
        f"kind adaptive also reads {TRAIN_SUCCESS_TOPIC} (std_msgs/Float64MultiArray, the",
        "training success rate of every earlier epoch, latched by the agent).",
        "Floats need a decimal point (e0:=1.0, not e0:=1); parameters are read at startup.",
        "",
        f"kind is one of: {', '.join(KINDS)}.",
        "power: eps(k) = em + ((s - k)/s)^alpha (e0 - em) for 0 <= k <= s (s = decay_epochs),",
        "then em; linear is power with alpha = 1; exponential falls geometrically to em at s;",
        "step drops (e0 - em)/steps at equal intervals; constant is em from epoch 0 (the",
        "baseline); adaptive multiplies epsilon by adaptive_factor whenever the last",
        "adaptive_window epochs at it reached adaptive_target training success.",
        "",
        "Exit codes: 0 stopped by SIGINT/SIGTERM or --help, 2 unexpected arguments or an",
        "invalid parameter (docs/exit-codes.md).",
    ]
    return "\n".join(lines)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C or SIGTERM; return the process exit status.

    ``args`` is a full argv (program name first), ``sys.argv`` when None. Exit status
    (``pccl_msgs_py.exit_codes``) 0 after a normal stop or ``--help``, 2 for an invalid
    parameter or unexpected or malformed arguments.
    """
    argv = list(sys.argv if args is None else args)
    try:
        user_args = remove_ros_args(argv)[1:]
    except Exception as exc:  # rcl's parse error type lives in a private module
        print(f"invalid ROS arguments: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if any(a in ("-h", "--help") for a in user_args):
        print(format_help())
        return EXIT_OK
    if user_args:
        print(f"unexpected arguments {user_args}; parameters go after --ros-args -p "
              "(NAME:=VALUE); see --help", file=sys.stderr)
        return EXIT_USAGE
    rclpy.init(args=argv)
    node: CurriculumNode | None = None
    try:
        node = CurriculumNode()
        # Not rclpy.spin: its executor builds a wait set per spin, and a SIGINT that shuts
        # the context down between two spins made it raise RCLError (seen in 3 of 3 test
        # passes of the ROS tests under load); this loop checks rclpy.ok before each spin.
        spin_until_shutdown(make_executor(node))
    except CurriculumConfigError:
        return EXIT_USAGE  # already logged by the node, naming the parameter
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:  # rclpy's own error type has no public name
        if rclpy.ok():
            raise
        # the context was shut down (SIGINT/SIGTERM) while the executor was waiting
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
