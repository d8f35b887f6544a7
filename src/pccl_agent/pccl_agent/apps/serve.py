"""``serve``: reach the poses other systems publish, with a trained policy, and report each.

Listens on ``pccl/goal`` (geometry_msgs/PoseStamped), reaches each accepted goal with the
run's greedy policy from wherever the arm is (no reset between goals unless
--reset-each-goal), until its reading is within the aim (--aim-fraction x --epsilon; the
aim is the policy's UVFA input; defaults: the run's task.aim_fraction and e_m) or
--max-steps steps (default: the run's episode length), and publishes one
``pccl/reach_result`` per goal received. ``--arm sim`` starts a MuJoCo ``sim_node`` as a
child process (a venv has no ``launch``; its log goes to --log-dir) and ends it on exit;
``--arm attach`` drives whatever arm node serves the contract in the namespace (sim_node,
or a real-arm bridge started by ``serve.launch.py``).

Goals. Frame ``base_link`` only: this stack does no TF lookups, so a pose in any other frame
is rejected (transform it first). Also rejected, before the arm is touched: NaN or inf
values, a quaternion whose norm is off 1 by more than 1e-3, a position outside the arm's
reach (a shell around the shoulder from the kinematics), tool0 or the wrist centre below
the table plus clearance (defaults: the run's goal sampler), outside an optional --box, or,
for a policy trained with the planar wrist coupling (its arm keeps tool0's z axis
horizontal), with tool0's z axis tilted more than epsilon out of the horizontal plane.
See ``pccl_agent.task.validation``. Give every goal a distinct ``header.stamp``: results
name their goal by it.

Goals that arrive during a reach (--goal-policy):
  queue (default)  FIFO, up to --queue-size waiting goals; a goal arriving at a full queue
                   is rejected ("queue full"). Each queued goal starts where the last ended.
  preempt          the newest accepted goal wins: the running reach stops after the step in
                   flight (reported WARN, outcome 'preempted') and the new goal starts from
                   there; a goal still waiting when a newer one arrives is reported
                   'preempted' with 0 steps. A rejected goal pre-empts nothing.

Result (diagnostic_msgs/DiagnosticStatus on ``pccl/reach_result``, reliable, volatile):
  level    OK = reached within epsilon; WARN = step budget exhausted or pre-empted;
           ERROR = goal rejected (the arm did not move) or the arm failed during the reach
  name     this node's fully qualified name
  message  the reason, for a person
  values   (strings; floats as Python reprs, 'nan' where not measured):
    goal_stamp_ns          header.stamp of the goal, integer nanoseconds
    success                'true' | 'false'
    steps                  policy steps taken for this goal (0 if rejected or not started)
    position_error_m       tool0 distance from the goal position at the final state
    orientation_error_rad  orientation distance at the final state (the run's
                           orientation_distance: geodesic angle by default)
    epsilon                the precision the goal was reached for
    outcome                reached | budget_exhausted | preempted | rejected | arm_error
    max_steps              the step budget
    goal_frame_id          the goal's header.frame_id
    final_stamp_ns         stamp of the arm state the errors were measured at ('' if none)
    final_joint_positions  that state's six joint angles, rad, comma-separated, in UR joint
                           order (shoulder_pan ... wrist_3); '' if none
    start_joint_positions  the joint angles the reach started from, same format

Exit codes (docs/exit-codes.md): 2 bad arguments or an unusable checkpoint or config,
3 no arm node appeared within --discovery-timeout, 4 the sim_node child died, 130 stopped
by SIGINT/SIGTERM (its normal end: serve runs until stopped).
"""

from __future__ import annotations

import argparse
import copy
import itertools
import logging
import math
import signal
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from pccl_agent.config import ARM_MODES
from pccl_agent.serving.goal_queue import GOAL_POLICIES, ReachReport, ServeSettings
from pccl_agent.serving.shipped import SHIPPED_POLICY, shipped_policy_dir
from pccl_agent.training.checkpoint import CheckpointError
from pccl_msgs_py.bags import BagError, check_new_bag
from pccl_msgs_py.contract import GOAL_TOPIC
from pccl_msgs_py.exit_codes import (
    EXIT_INTERRUPTED,
    EXIT_NODE_DIED,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
)

if TYPE_CHECKING:  # rclpy, torch and pinocchio load only once the arguments are good
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped

    from pccl_agent.config import ExperimentConfig
    from pccl_agent.serving.reacher import Reacher
    from pccl_agent.task.validation import GoalValidator, WorkspaceConfig
    from pccl_agent.training.policy import TrainedPolicy
    from pccl_agent.training.recording import LiveRecorder
    from pccl_agent.transports.graph import NodeGraph
    from pccl_agent.transports.ros import AgentRosInterface

logger = logging.getLogger("pccl_agent.apps.serve")

EXIT_SILENT = EXIT_UNAVAILABLE
"""No arm node appeared (the shared table's 'unavailable' code)."""
ARMS = ("sim", "attach")
SIM_IDLE_PUBLISH_HZ = 10.0
"""With --arm sim, the sim publishes its state at this rate between goals (like a driver)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="serve",
        allow_abbrev=False,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: serve --checkpoint runs/my-run --arm sim --arm-mode dynamic\n"
               "Arguments after --ros-args go to rclpy (remaps, e.g. -r __ns:=/arm2).",
    )
    p.add_argument("--checkpoint", default=None, metavar="RUN_DIR|FILE.pt",
                   help="a run folder (its checkpoint.pt and config.yaml), a committed "
                        "run record (docs/results/runs/<grid>/<run>: its policy.pt and "
                        "config.yaml) or a checkpoint file with config.yaml beside it "
                        "(default: the shipped policy, pccl_agent/policies/"
                        f"{SHIPPED_POLICY}: seed 0 of the any-pose recipe)")
    p.add_argument("--epsilon", type=float, default=None,
                   help="success precision (m and rad), also the policy's UVFA input "
                        "(default: the run's final precision e_m)")
    p.add_argument("--aim-fraction", type=float, default=None, metavar="F",
                   help="ask the policy for F x epsilon and stop when the reading is "
                        "there, so reading noise inside the margin cannot end a reach "
                        "short of epsilon (0 < F <= 1; default: the run's "
                        "task.aim_fraction)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="step budget per goal (default: the run's task.max_steps)")
    p.add_argument("--arm", choices=ARMS, default="sim",
                   help="sim: start a MuJoCo sim_node child; attach: use the running arm "
                        "node (default sim)")
    p.add_argument("--arm-mode", choices=ARM_MODES, default=None,
                   help="--arm sim: simulator mode (default: the run's train.arm_mode)")
    p.add_argument("--standin", action="store_true",
                   help="--arm sim: simulate the real-robot stand-in instead (the dynamic "
                        "arm with 0.002 rad joint-reading noise and 50 ms dead time, as "
                        "the experiments' stand-in evaluation)")
    p.add_argument("--goal-policy", choices=GOAL_POLICIES, default="queue",
                   help="what a goal arriving during a reach does (default queue)")
    p.add_argument("--queue-size", type=int, default=16,
                   help="queue: most goals waiting at once (default 16)")
    p.add_argument("--reset-each-goal", action="store_true",
                   help="reset the arm to its initial pose before each goal (default: start "
                        "from where the arm is)")
    p.add_argument("--namespace", default="",
                   help="ROS namespace of the contract topics, for this node and the sim "
                        "child (a '--ros-args -r __ns:=/ns' remap counts too)")
    p.add_argument("--table-height", type=float, default=None,
                   help="table plane z in base_link, m (default: the run's goals.table_height)")
    p.add_argument("--min-clearance", type=float, default=None,
                   help="tool0 and wrist centre above the table, m (default: the run's "
                        "goals.min_clearance)")
    p.add_argument("--reach-margin", type=float, default=0.0,
                   help="shrink the arm's outer reach by this much, m (default 0)")
    p.add_argument("--box", default=None, metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
                   help="also require goal positions in this box (m, base_link)")
    p.add_argument("--arm-timeout", type=float, default=10.0,
                   help="seconds to wait for the arm's answer to a step (default 10)")
    p.add_argument("--discovery-timeout", type=float, default=30.0,
                   help="seconds to wait at start for the arm node (default 30)")
    p.add_argument("--log-dir", default=None,
                   help="--arm sim: folder for sim_node.log (default: a new temporary folder)")
    p.add_argument("--record-bag", metavar="DIR",
                   help="record joint states, tool pose, goals, commands, epsilon and reach "
                        "results as a rosbag2 MCAP folder DIR (new or empty), on the wall "
                        "clock; play it back with: viewer --bag DIR")
    return p


def parse_box(text: str | None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """'x0,y0,z0,x1,y1,z1' -> ((x0, y0, z0), (x1, y1, z1)); None -> ((), ())."""
    if text is None:
        return (), ()
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--box needs six numbers, got '{text}'") from None
    if len(values) != 6:
        raise ValueError(f"--box needs six numbers XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX, got "
                         f"{len(values)}")
    return tuple(values[:3]), tuple(values[3:])


def check_arguments(args: argparse.Namespace) -> None:
    """Raise ValueError naming the first bad argument (before anything heavy loads)."""
    if args.epsilon is not None and not (math.isfinite(args.epsilon) and args.epsilon > 0):
        raise ValueError(f"--epsilon must be a finite number > 0, got {args.epsilon}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.aim_fraction is not None and not 0 < args.aim_fraction <= 1:  # refuses NaN
        raise ValueError(f"--aim-fraction must be in (0, 1], got {args.aim_fraction}")
    if args.queue_size < 1:
        raise ValueError(f"--queue-size must be >= 1, got {args.queue_size}")
    for flag in ("arm_timeout", "discovery_timeout"):
        value = getattr(args, flag)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{flag.replace('_', '-')} must be > 0, got {value}")
    if args.arm_mode is not None and args.arm != "sim":
        raise ValueError("--arm-mode applies to --arm sim only (an attached arm has its own)")
    if args.standin and (args.arm != "sim" or args.arm_mode not in (None, "dynamic")):
        raise ValueError("--standin applies to --arm sim only, and is the dynamic arm "
                         "(leave out --arm-mode)")
    parse_box(args.box)


def resolve_settings(args: argparse.Namespace, config: ExperimentConfig) -> ServeSettings:
    """Serving settings from the flags, defaults from the run's config (e_m, max_steps)."""
    return ServeSettings(
        epsilon=config.final_precision if args.epsilon is None else float(args.epsilon),
        max_steps=config.task.max_steps if args.max_steps is None else int(args.max_steps),
        goal_policy=args.goal_policy, queue_size=args.queue_size,
        reset_each_goal=args.reset_each_goal)


def tilt_rule(max_tilt: float) -> str:
    """The startup log's words for the tool-axis rule ('' when there is none)."""
    if math.isinf(max_tilt):
        return ""
    return f"; tool0's z axis within {max_tilt:g} rad of horizontal (planar wrist coupling)"


def resolve_workspace(args: argparse.Namespace, config: ExperimentConfig) -> WorkspaceConfig:
    """The goal workspace from the flags; table and clearance default to the run's goals."""
    from pccl_agent.task.validation import WorkspaceConfig

    box_lower, box_upper = parse_box(args.box)
    goals = config.goals
    task = config.task
    # A planar-coupled arm keeps tool0's z axis horizontal: a goal tilted by more than
    # epsilon is out of reach within epsilon (geodesic orientation distance).
    planar = (task.wrist_coupling and task.wrist_coupling_rule == "planar"
              and task.orientation_distance == "geodesic")
    max_tilt = resolve_settings(args, config).epsilon if planar else math.inf
    return WorkspaceConfig(
        table_height=goals.table_height if args.table_height is None else args.table_height,
        min_clearance=goals.min_clearance if args.min_clearance is None
        else args.min_clearance,
        reach_margin=args.reach_margin, box_lower=box_lower, box_upper=box_upper,
        max_tool_axis_tilt=max_tilt).validate()


def result_message(report: ReachReport, name: str) -> DiagnosticStatus:
    """The ``pccl/reach_result`` message of one goal (see the module docstring)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    level = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
             "ERROR": DiagnosticStatus.ERROR}[report.severity]
    return DiagnosticStatus(level=level, name=name, message=report.message, hardware_id="",
                            values=[KeyValue(key=k, value=v) for k, v in report.values().items()])


class GoalServer:
    """The serve node's goal side over ROS: ``pccl/goal`` in, ``pccl/reach_result`` out.

    Everything runs on the agent node's one EventsExecutor thread: goal callbacks fire
    while the arm is being stepped (RosArm spins it while it waits), so a goal can queue or
    pre-empt mid-reach. The queue's rules are ``serving.goal_queue.GoalQueue``'s.
    """

    def __init__(self, ros: AgentRosInterface, reacher: Reacher, validator: GoalValidator,
                 settings: ServeSettings, recorder: LiveRecorder | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import PoseStamped

        from pccl_agent.serving.goal_queue import GoalQueue
        from pccl_msgs_py import contract
        from pccl_msgs_py.qos import STATUS_QOS

        self.ros = ros
        self.recorder = recorder  # --record-bag: goals and results go into the bag too
        node = ros.node
        self.name = node.get_fully_qualified_name()
        self._result_pub = node.create_publisher(DiagnosticStatus, contract.REACH_RESULT_TOPIC,
                                                 STATUS_QOS)
        self.queue = GoalQueue(reacher, validator, settings, self._publish, node.get_logger())
        self._goal_sub = node.create_subscription(PoseStamped, contract.GOAL_TOPIC,
                                                  self._on_goal, STATUS_QOS)

    def _on_goal(self, msg: PoseStamped) -> None:
        from pccl_msgs_py.conversions import stamp_to_ns

        p, o = msg.pose.position, msg.pose.orientation
        if self.recorder is not None:
            self.recorder.goal([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
        self.queue.offer(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                         [p.x, p.y, p.z], [o.x, o.y, o.z, o.w])

    def _publish(self, report: ReachReport) -> None:
        self._result_pub.publish(result_message(report, self.name))
        if self.recorder is not None:
            self.recorder.reach_result(report.severity, report.message, report.values(),
                                       self.name)

    def abandon_pending(self, reason: str) -> None:
        self.queue.abandon_pending(reason)

    def has_pending(self) -> bool:
        return self.queue.has_pending()

    def run_next(self) -> None:
        self.queue.run_next(shutting_down=lambda: not self.ros.context.ok())


def namespace_remap(ros_args: list[str]) -> str | None:
    """The namespace an ``-r __ns:=/ns`` (or ``--remap``) in ``ros_args`` sets, if any."""
    found = None
    for flag, value in itertools.pairwise(ros_args):
        if flag in ("-r", "--remap") and value.startswith("__ns:="):
            found = value.removeprefix("__ns:=")
    return found


def sim_child_config(config: ExperimentConfig, args: argparse.Namespace,
                     ros_args: list[str]) -> ExperimentConfig:
    """The run's config as the ``--arm sim`` child should simulate it: --arm-mode or
    --standin applied, and the namespace this node lives in."""
    sim_config = copy.deepcopy(config)
    if args.arm_mode is not None:
        sim_config.train.arm_mode = args.arm_mode
    if args.standin:
        from pccl_agent.config import REAL_ROBOT_STANDIN

        sim_config.train.arm_mode = REAL_ROBOT_STANDIN["arm_mode"]
        sim_config.train.position_noise_std = REAL_ROBOT_STANDIN["position_noise_std"]
        sim_config.train.actuation_delay_s = REAL_ROBOT_STANDIN["actuation_delay_s"]
    # The sim child lives where this node does: --namespace, or a remap from --ros-args.
    sim_config.train.namespace = namespace_remap(ros_args) or args.namespace
    return sim_config


def _sim_graph(config: ExperimentConfig, args: argparse.Namespace, ros_args: list[str]
               ) -> NodeGraph:
    from pccl_agent.training.trainer import seeds_for
    from pccl_agent.transports.graph import NodeGraph, sim_node_args

    sim_config = sim_child_config(config, args, ros_args)
    log_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="pccl_serve_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    seed = seeds_for(config.train.seed)["sim"]
    specs = [("sim_node", "pccl_sim_bridge.sim_node",
              sim_node_args(sim_config, seed, idle_publish_hz=SIM_IDLE_PUBLISH_HZ))]
    logger.info("sim_node (mode %s) log: %s", sim_config.train.arm_mode, log_dir / "sim_node.log")
    return NodeGraph(sim_config, log_dir, seed, specs=specs)


def fail(message: str, code: int = EXIT_USAGE) -> int:
    """Print ``serve: message`` on stderr; return the exit code."""
    print(f"serve: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = build_parser().parse_args(argv[:split])
    ros_args = argv[split:]

    try:
        check_arguments(args)
        if args.record_bag is not None:
            check_new_bag(args.record_bag)
    except (ValueError, BagError) as exc:
        return fail(str(exc))

    # Heavy imports (torch, pinocchio, rclpy) only after the arguments are known good.
    from pccl_agent.task.validation import GoalValidator
    from pccl_agent.training.policy import load_policy

    shipped = args.checkpoint is None
    try:
        policy = load_policy(shipped_policy_dir() if shipped else args.checkpoint)
    except (CheckpointError, FileNotFoundError) as exc:
        return fail(f"cannot load the policy: {exc}")
    if args.aim_fraction is not None:
        policy.config.task.aim_fraction = args.aim_fraction  # policy.task reads it
    try:
        validator = GoalValidator(resolve_workspace(args, policy.config))
    except ValueError as exc:
        return fail(f"bad workspace: {exc}")
    settings = resolve_settings(args, policy.config)
    recorder = None
    if args.record_bag is not None:
        from pccl_agent.training.recording import LiveRecorder
        from pccl_msgs_py.bags import BagWriter

        try:
            recorder = LiveRecorder(BagWriter(args.record_bag, namespace_remap(ros_args)
                                              or args.namespace))
        except BagError as exc:
            return fail(str(exc))
    try:
        return _serve(policy, validator, settings, args, ros_args, recorder)
    finally:
        if recorder is not None:
            print(f"serve: recorded {recorder.writer.finish()}", file=sys.stderr)


def _serve(policy: TrainedPolicy, validator: GoalValidator, settings: ServeSettings,
           args: argparse.Namespace, ros_args: list[str],
           recorder: LiveRecorder | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from pccl_agent.serving.reacher import Reacher
    from pccl_agent.transports.ros import AgentRosInterface
    from pccl_msgs_py.arm import ArmTimeoutError

    graph = _sim_graph(policy.config, args, ros_args) if args.arm == "sim" else None
    ros = None
    # rclpy turns SIGINT into a context shutdown but leaves SIGTERM fatal (measured: exit
    # 143, sim child orphaned): make SIGTERM an interrupt, so the finally below runs.
    previous_sigterm = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if graph is not None:
            graph.start()
        ros = AgentRosInterface(args.namespace, args.arm_timeout, need_curriculum=False,
                                ros_args=ros_args, spin_while_stepping=True)
        arm = ros.arm if recorder is None else recorder.wrap(ros.arm)
        if recorder is not None:
            recorder.epsilon(settings.epsilon)
        reacher = Reacher(policy, arm, settings.max_steps, settings.reset_each_goal)
        server = GoalServer(ros, reacher, validator, settings, recorder)
        log = ros.node.get_logger()
        try:
            ros.wait_for_graph(args.discovery_timeout)
        except ArmTimeoutError as exc:
            if graph is not None:
                graph.check_alive()  # a crashed sim explains the silence best
            server.abandon_pending(f"no arm node: {exc}")
            return fail(f"{exc}", EXIT_SILENT)
        env = validator.envelope
        which = (f"the shipped default policy '{SHIPPED_POLICY}' ({policy.checkpoint_path}; "
                 "--checkpoint serves another)" if args.checkpoint is None
                 else str(policy.checkpoint_path))
        log.info(f"serving {which} (epoch {policy.epoch}) on "
                 f"{ros.node.resolve_topic_name(GOAL_TOPIC)}: epsilon {settings.epsilon:g} "
                 f"(aiming at {policy.task.aim(settings.epsilon):g}), "
                 f"max {settings.max_steps} steps, goal policy {settings.goal_policy}, arm "
                 f"{args.arm}; reach {env.min_reach:.3f}..{validator.max_reach:.3f} m from "
                 f"the shoulder{tilt_rule(validator.config.max_tool_axis_tilt)}")
        while rclpy.ok(context=ros.context):
            if server.has_pending():
                server.run_next()
            else:
                ros.spin_until(server.has_pending, 0.2)
            if graph is not None:
                graph.check_alive()
        return EXIT_INTERRUPTED  # the loop ends only when a signal shut the context down
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_INTERRUPTED
    except RuntimeError as exc:
        if "exited with code" in str(exc):
            return fail(str(exc), EXIT_NODE_DIED)
        if ros is not None and not rclpy.ok(context=ros.context):
            return EXIT_INTERRUPTED  # shut down by a signal while a step was in flight
        raise
    finally:
        signal.signal(signal.SIGTERM, previous_sigterm)
        if ros is not None:
            ros.close()
        if graph is not None:
            graph.stop()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


if __name__ == "__main__":
    sys.exit(main())
