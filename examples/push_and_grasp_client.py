#!/usr/bin/env python3
"""The paper's push and grasp scenarios as a client of ``serve``.

Sends four goal poses on ``pccl/goal``, one after another, waits (bounded) for each
``pccl/reach_result`` and prints a summary table:

  push:   pre-push pose A (beside the juice box), then B (the box pushed 0.17 m along -y)
  grasp:  pre-grasp pose A (in front of the cup), then B (above the basket)

In the paper an object-perception system (RACE) supplies these poses and does the grasping
and releasing in between; here they are fixed, and nothing is grasped. Every pose is
``base_link`` (x forward, y left, z up; the robot stands on the table at z = 0) and is the
Pinocchio FK of the joint angles listed with it, rounded to 1e-6: reachable by
construction, inside the default goal-sampling box, with the paper's wrist coupling
(wrist_1 = -shoulder_lift - elbow, so the tool stays horizontal, as at the paper's start
pose), and with the forearm, wrist and tool about 0.15 m or more above the table.
``tests/unit/test_validation.py`` checks all of that.

    python examples/push_and_grasp_client.py [--namespace /ns] [--timeout 60]

Start ``serve`` first (``serve --checkpoint RUN_DIR --arm sim``). Exit codes: 0 every goal
got a result (reached or not), 3 a result (or the serve node) did not come in time.
Needs only rclpy, geometry_msgs and diagnostic_msgs.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

GOAL_TOPIC = "pccl/goal"
RESULT_TOPIC = "pccl/reach_result"
FRAME = "base_link"
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""As the contract's STATUS_QOS: reliable, volatile, a short backlog."""
SETTLE_S = 1.0
"""Extra wait after discovery: the first message right after matching can be lost."""
EXIT_OK, EXIT_TIMEOUT = 0, 3
LEVELS = {DiagnosticStatus.OK: "OK", DiagnosticStatus.WARN: "WARN",
          DiagnosticStatus.ERROR: "ERROR", DiagnosticStatus.STALE: "STALE"}


@dataclass(frozen=True)
class Waypoint:
    """A goal pose of a scenario, with the joint angles it is the FK of."""

    scenario: str
    name: str
    joints: tuple[float, ...]  # rad, UR joint order
    position: tuple[float, float, float]  # m, base_link
    quat_xyzw: tuple[float, float, float, float]


WAYPOINTS = (
    Waypoint("push", "pre-push A", (-1.524, -1.266, 2.212, -0.946, 1.618, -1.571),
             (0.149811, -0.449926, 0.150104), (0.500051, 0.499949, -0.500153, 0.499847)),
    Waypoint("push", "push B", (-1.539, -0.98, 1.725, -0.745, 1.603, -1.571),
             (0.149883, -0.620133, 0.149861), (0.500051, 0.499949, -0.500153, 0.499847)),
    Waypoint("grasp", "pre-grasp A", (-1.075, -1.204, 1.927, -0.723, 1.281, -1.571),
             (0.400104, -0.399734, 0.200035), (0.270468, 0.653335, -0.270601, 0.65328)),
    Waypoint("grasp", "above-basket B", (-2.572, -1.433, 1.648, -0.215, 0.57, -1.571),
             (-0.29999, -0.449977, 0.400097), (0.500051, 0.499949, -0.500153, 0.499847)),
)


def goal_msg(waypoint: Waypoint, stamp_ns: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = FRAME
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = waypoint.position
    o.x, o.y, o.z, o.w = waypoint.quat_xyzw
    return msg


class PushGraspClient:
    """Publishes goals and collects results by goal stamp, in its own rclpy context."""

    def __init__(self, namespace: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("push_and_grasp_client", namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.goal_pub = self.node.create_publisher(PoseStamped, GOAL_TOPIC, QOS)
        self.results: dict[int, DiagnosticStatus] = {}
        self.result_sub = self.node.create_subscription(DiagnosticStatus, RESULT_TOPIC,
                                                        self._on_result, QOS)

    def _on_result(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        try:
            self.results[int(values["goal_stamp_ns"])] = msg
        except (KeyError, ValueError):
            self.node.get_logger().warning(f"ignoring a result without goal_stamp_ns: {msg}")

    def spin_until(self, done, timeout_s: float) -> bool:
        """Spin until ``done()`` or the timeout; never unbounded."""
        deadline = time.monotonic() + timeout_s
        while not done():
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not rclpy.ok(context=self.context):
                return False
            self.executor.spin_once(timeout_sec=min(0.05, remaining))
        return True

    def wait_for_server(self, timeout_s: float) -> bool:
        found = self.spin_until(lambda: self.goal_pub.get_subscription_count() > 0
                                and self.result_sub.get_publisher_count() > 0, timeout_s)
        if found:
            self.spin_until(lambda: False, SETTLE_S)
        return found

    def reach(self, waypoint: Waypoint, timeout_s: float) -> DiagnosticStatus | None:
        """Send one goal; its result, or None after ``timeout_s``."""
        stamp_ns = time.time_ns()
        self.goal_pub.publish(goal_msg(waypoint, stamp_ns))
        if self.spin_until(lambda: stamp_ns in self.results, timeout_s):
            return self.results[stamp_ns]
        return None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def summary(rows: list[tuple[Waypoint, DiagnosticStatus | None]]) -> str:
    header = (f"{'scenario':<8} {'waypoint':<15} {'result':<6} {'success':<7} {'steps':>5} "
              f"{'pos err m':>9} {'orient err rad':>14}  outcome")
    lines = [header, "-" * len(header)]
    for waypoint, result in rows:
        if result is None:
            lines.append(f"{waypoint.scenario:<8} {waypoint.name:<15} {'-':<6} {'-':<7} "
                         f"{'-':>5} {'-':>9} {'-':>14}  no result in time")
            continue
        v = {kv.key: kv.value for kv in result.values}
        lines.append(
            f"{waypoint.scenario:<8} {waypoint.name:<15} "
            f"{LEVELS.get(result.level, str(result.level)):<6} {v.get('success', '?'):<7} "
            f"{v.get('steps', '?'):>5} {float(v.get('position_error_m', 'nan')):>9.4f} "
            f"{float(v.get('orientation_error_rad', 'nan')):>14.4f}  {v.get('outcome', '?')}"
            + (f": {result.message}" if result.level == DiagnosticStatus.ERROR else ""))
    return "\n".join(lines)


def add_client_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every goal client takes: where serve is and how long to wait."""
    parser.add_argument("--namespace", default="", help="namespace of the serve node")
    parser.add_argument("--timeout", type=float, default=60.0,
                        help="seconds to wait for each result (default 60)")
    parser.add_argument("--discovery-timeout", type=float, default=30.0,
                        help="seconds to wait for the serve node (default 30)")


def reach_all(name: str, args: argparse.Namespace, poses: tuple[Waypoint, ...] | list[Waypoint]
              ) -> list[tuple[Waypoint, DiagnosticStatus | None]] | None:
    """Send ``poses`` one after another and collect each result; None if no serve node
    appeared. Stops at the first pose without a result in time (the next one only makes
    sense once this one is done) or at Ctrl-C."""
    client = PushGraspClient(args.namespace)
    rows: list[tuple[Waypoint, DiagnosticStatus | None]] = []
    try:
        if not client.wait_for_server(args.discovery_timeout):
            print(f"{name}: no serve node on {client.node.resolve_topic_name(GOAL_TOPIC)} "
                  f"within {args.discovery_timeout:g} s", file=sys.stderr)
            return None
        for waypoint in poses:
            result = client.reach(waypoint, args.timeout)
            rows.append((waypoint, result))
            if result is None:
                break
    except KeyboardInterrupt:
        pass
    finally:
        client.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, allow_abbrev=False,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_client_arguments(parser)
    args = parser.parse_args(argv)
    rows = reach_all("push_and_grasp_client", args, WAYPOINTS)
    if rows is None:
        return EXIT_TIMEOUT
    print(summary(rows))
    complete = len(rows) == len(WAYPOINTS) and all(r is not None for _, r in rows)
    if not complete:
        print(f"push_and_grasp_client: no result within {args.timeout:g} s", file=sys.stderr)
        return EXIT_TIMEOUT
    reached = sum(1 for _, r in rows if r.level == DiagnosticStatus.OK)
    print(f"{len(rows)} results, {reached} reached")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
