"""Benchmark: ROS lockstep step rate of sim_node vs a bare rclpy ping-pong of the same messages.

One run starts two servers on a private ROS domain (localhost discovery):
  (a) a tiny echo node (this file with --echo-node) that answers each JointState command on
      ``/bare/pccl/joint_increment`` with one JointState on ``/bare/joint_states`` and one
      PoseStamped on ``/bare/pccl/ee_pose`` carrying the command's stamp (EventsExecutor,
      messages as bytes like sim_node's, no validation, no simulation);
  (b) the real ``sim_node`` in kinematic mode under ``/sim`` (validation, clamping, MuJoCo
      step, Pinocchio FK, the same two answers).
The same client drives both: the agent's own ``LockstepChannel`` (send an increment, take
until the joint state AND the pose with that stamp are in, polling before it blocks), in
interleaved rounds; the table gives the median round. Budget
(DESIGN.md): the lockstep step within 2x of the bare ping-pong. Everything started here is
ended here (SIGINT, then terminate, then kill).

    .venv/bin/python benchmarks/bench_ros_lockstep.py
    .venv/bin/python benchmarks/bench_ros_lockstep.py --steps 5000 --rounds 10 --domain 13
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET_RATIO = 2.0
DISCOVERY_TIMEOUT_S = 30.0
ANSWER_TIMEOUT_S = 2.0


# -- the bare echo server (runs in a child process) -----------------------------------------
def echo_node_main(namespace: str) -> int:
    """Answers each command with the two answers, as bytes (what sim_node sends), no work."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState

    from pccl_msgs_py import contract
    from pccl_msgs_py.qos import LOCKSTEP_QOS
    from pccl_msgs_py.spinning import make_executor, spin_until_shutdown
    from pccl_msgs_py.wire import decode_joint_state, encode_joint_state, encode_pose

    rclpy.init(args=["echo_node"])
    node = rclpy.create_node("echo_node", namespace=namespace)
    joint_pub = node.create_publisher(JointState, contract.JOINT_STATES_TOPIC, LOCKSTEP_QOS)
    pose_pub = node.create_publisher(PoseStamped, contract.EE_POSE_TOPIC, LOCKSTEP_QOS)
    zeros, origin, identity = np.zeros(6), np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])

    def on_command(raw: bytes) -> None:
        command = decode_joint_state(raw)
        joint_pub.publish(encode_joint_state(command.stamp_ns, command.position, zeros, zeros))
        pose_pub.publish(encode_pose(command.stamp_ns, origin, identity))

    node.create_subscription(JointState, contract.JOINT_INCREMENT_TOPIC, on_command,
                             LOCKSTEP_QOS, raw=True)
    try:
        spin_until_shutdown(make_executor(node))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# -- the client --------------------------------------------------------------------------------
class Target:
    """The client side of one server: the agent's own LockstepChannel in its namespace."""

    def __init__(self, context, namespace: str, label: str) -> None:
        from pccl_agent.transports.lockstep import LockstepChannel

        self.label = label
        self.channel = LockstepChannel(context, namespace)
        self.node = self.channel.node
        self.stamp_ns = 1_000_000_000
        self.latencies_us: list[float] = []

    def matched(self) -> bool:
        from pccl_msgs_py import contract

        return (self.channel.command_pub.get_subscription_count() >= 1
                and self.node.count_publishers(contract.JOINT_STATES_TOPIC) >= 1
                and self.node.count_publishers(contract.EE_POSE_TOPIC) >= 1)


def lockstep(target: Target, increment: np.ndarray, timeout_s: float = ANSWER_TIMEOUT_S
             ) -> bool:
    """One step as RosArm takes it: send, take until both answers carry the stamp."""
    channel = target.channel
    t0 = time.perf_counter()
    target.stamp_ns += 1000
    stamp = target.stamp_ns
    channel.forget()
    channel.send(stamp, increment)
    if not channel.wait_until(lambda: stamp in channel.joints and stamp in channel.poses,
                              timeout_s):
        return False
    target.latencies_us.append((time.perf_counter() - t0) * 1e6)
    return True


def stop(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(grace_s)
        return
    except subprocess.TimeoutExpired:
        proc.terminate()
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(grace_s)


def callback_work_us(n: int = 20_000) -> float:
    """What sim_node computes per command, without DDS: decode + check the command, step,
    FK, encode the two answers."""
    from pccl_msgs_py.conversions import command_increment_from_fields
    from pccl_msgs_py.wire import decode_joint_state, encode_joint_state, encode_pose
    from pccl_sim_bridge.kinematics import UR5eKinematics
    from pccl_sim_bridge.simulator import SimConfig, UR5eSim

    sim, kin = UR5eSim(SimConfig(mode="kinematic")), UR5eKinematics()
    rng = np.random.default_rng(1)
    commands = [encode_joint_state(k + 1, rng.uniform(-1, 1, 6) * math.pi / 6)
                for k in range(1000)]
    t0 = time.perf_counter()
    for k in range(n):
        if k % 100 == 0:
            sim.reset()
        command = decode_joint_state(commands[k % 1000])
        increment = command_increment_from_fields(command.names, command.position,
                                                  command.stamp_ns, -1)
        report = sim.step(increment)
        pose = kin.fk(report.position)
        encode_joint_state(command.stamp_ns, report.position, report.velocity, report.effort)
        encode_pose(command.stamp_ns, pose.position, pose.quat_xyzw)
    return (time.perf_counter() - t0) / n * 1e6


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def run_benchmark(args: argparse.Namespace) -> int:
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    logs = Path(tempfile.mkdtemp(prefix="bench_ros_lockstep_"))
    commands = {
        "bare": [sys.executable, str(Path(__file__).resolve()), "--echo-node", "/bare"],
        "sim": [sys.executable, "-m", "pccl_sim_bridge.sim_node", "--namespace", "/sim",
                "--ros-args", "-p", "mode:=kinematic", "-p", "idle_publish_hz:=0.0",
                "--log-level", "warn"],
    }
    procs: dict[str, subprocess.Popen] = {}
    context = None
    targets: list[Target] = []
    try:
        for name, cmd in commands.items():
            with (logs / f"{name}.log").open("w") as log:
                procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)

        import rclpy
        from rclpy.context import Context

        context = Context()
        rclpy.init(context=context)
        targets = [Target(context, "/bare", "(a) bare rclpy echo (EventsExecutor)"),
                   Target(context, "/sim", "(b) sim_node, kinematic")]

        def check_alive() -> None:
            for name, proc in procs.items():
                if proc.poll() is not None:
                    raise RuntimeError(f"{name} server exited (rc {proc.returncode}); log: "
                                       f"{(logs / f'{name}.log').read_text()[-2000:]}")

        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        t_start = time.monotonic()
        while not all(t.matched() for t in targets):
            check_alive()
            if time.monotonic() > deadline:
                raise RuntimeError(f"servers not discovered in {DISCOVERY_TIMEOUT_S} s")
            time.sleep(0.05)
        discovery_s = time.monotonic() - t_start
        zero = np.zeros(6)
        for target in targets:  # GOTCHAS: the first exchange after matching may be lost
            for _ in range(int(DISCOVERY_TIMEOUT_S)):
                check_alive()
                if lockstep(target, zero, timeout_s=1.0):
                    break
            else:
                raise RuntimeError(f"{target.label} never answered")

        rng = np.random.default_rng(args.seed)
        actions = rng.uniform(-1, 1, (4096, 6)) * math.pi / 6
        per_round = max(1, args.steps // args.rounds)
        for target in targets:  # warm-up
            for k in range(args.warmup):
                if not lockstep(target, actions[k % 4096]):
                    raise RuntimeError(f"{target.label}: no answer within {ANSWER_TIMEOUT_S} s")
            target.latencies_us.clear()
        rates: dict[str, list[float]] = {t.label: [] for t in targets}
        for r in range(args.rounds):
            order = targets if r % 2 == 0 else targets[::-1]
            for target in order:
                t0 = time.perf_counter()
                for k in range(per_round):
                    if not lockstep(target, actions[(r * per_round + k) % 4096]):
                        check_alive()
                        raise RuntimeError(
                            f"{target.label}: no answer within {ANSWER_TIMEOUT_S} s")
                rates[target.label].append(per_round / (time.perf_counter() - t0))
        check_alive()
    finally:
        for target in targets:
            target.channel.close()
        if context is not None:
            rclpy.try_shutdown(context=context)
        for proc in procs.values():
            stop(proc)

    work_us = callback_work_us()
    load = os.getloadavg()
    print(f"machine: {machine_line()}; load avg {load[0]:.2f} (at end); "
          f"{datetime.date.today().isoformat()}")
    print(f"ROS_DOMAIN_ID={args.domain}, LOCALHOST discovery ({discovery_s:.1f} s); "
          f"{per_round * args.rounds} lockstep steps per server in {args.rounds} interleaved "
          f"rounds after {args.warmup} warm-up steps\n")
    print("| server | round trips/s (median round) | best round | median us | p99 us | "
          "max us |")
    print("|---|---:|---:|---:|---:|---:|")
    med = {}
    for target in targets:
        lat = np.array(target.latencies_us)
        med[target.label] = statistics.median(rates[target.label])
        print(f"| {target.label} | {med[target.label]:,.0f} | {max(rates[target.label]):,.0f} "
              f"| {np.median(lat):.0f} | {np.percentile(lat, 99):.0f} | {lat.max():.0f} |")
    bare, sim = (med[t.label] for t in targets)
    ratio = bare / sim
    verdict = "met" if ratio <= BUDGET_RATIO else "MISSED"
    print(f"\nlockstep step time / bare ping-pong time: {ratio:.2f}x "
          f"(budget <= {BUDGET_RATIO:.0f}x: {verdict})")
    print(f"sim_node's per-command work without DDS (parse + clamp + MuJoCo step + FK + 2 "
          f"messages): {work_us:.1f} us")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=10_000, help="timed steps per server")
    ap.add_argument("--rounds", type=int, default=10, help="interleaved rounds")
    ap.add_argument("--warmup", type=int, default=300, help="untimed steps per server first")
    ap.add_argument("--domain", type=int, default=13,
                    help="private ROS_DOMAIN_ID (0-101; default 13: the tests use 20-99)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random increments")
    ap.add_argument("--echo-node", metavar="NAMESPACE", default=None,
                    help=argparse.SUPPRESS)  # internal: run the bare echo server
    args = ap.parse_args()
    if args.echo_node is not None:
        return echo_node_main(args.echo_node)
    return run_benchmark(args)


if __name__ == "__main__":
    sys.exit(main())
