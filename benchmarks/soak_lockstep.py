"""Soak: many lockstep steps through DDS against a real sim_node; nothing lost, memory flat.

Starts sim_node (kinematic) on a private domain, drives it with the agent's own RosArm,
checks every answer against an independent integration of the commands (with the same
clamping), and reports steps/s, lost or mismatched steps, and the RSS of both processes at
start and end. Usage: .venv/bin/python benchmarks/soak_lockstep.py --steps 1000000
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from pccl_agent.transports.ros import AgentRosInterface
from pccl_msgs_py.arm import ArmTimeoutError
from pccl_msgs_py.contract import MAX_STEP_RAD, PAPER_INITIAL_POSE, POSITION_LIMITS
from pccl_sim_bridge.simulator import clamp_setpoint


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--reset-every", type=int, default=1000)
    parser.add_argument("--rss-every", type=int, default=100_000,
                        help="print both RSS every this many steps (warm-up vs leak)")
    parser.add_argument("--domain", type=int, default=11,
                        help="ROS domain (default 11: the tests use 20-99)")
    args = parser.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sim = subprocess.Popen([sys.executable, "-m", "pccl_sim_bridge.sim_node", "--ros-args",
                            "-p", "mode:=kinematic", "-p", "idle_publish_hz:=0.0"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ros = None
    lost = mismatched = 0
    try:
        ros = AgentRosInterface(arm_timeout_s=5.0, need_curriculum=False)
        ros.wait_for_graph(30.0)
        arm = ros.arm
        arm.wait_until_ready(30.0)  # warm-up: the first answer after matching may be lost
        rng = np.random.default_rng(0)
        expected = np.asarray(PAPER_INITIAL_POSE, dtype=float)
        arm.reset()
        rss_start = (rss_mib(os.getpid()), rss_mib(sim.pid))
        t0 = time.perf_counter()
        for i in range(args.steps):
            if i % args.rss_every == 0:
                print(f"step {i:>9,}  agent {rss_mib(os.getpid()):7.1f} MiB  sim_node "
                      f"{rss_mib(sim.pid):7.1f} MiB  {time.perf_counter() - t0:7.0f} s",
                      flush=True)
            if i % args.reset_every == 0 and i:
                arm.reset()
                expected = np.asarray(PAPER_INITIAL_POSE, dtype=float)
            increment = rng.uniform(-1, 1, 6) * MAX_STEP_RAD * 0.2
            try:
                state = arm.step(increment)
            except ArmTimeoutError:
                lost += 1
                continue
            expected, _, _ = clamp_setpoint(expected, increment, MAX_STEP_RAD, POSITION_LIMITS)
            if not np.array_equal(state.joint_positions, expected):
                mismatched += 1
                expected = state.joint_positions.copy()
        wall = time.perf_counter() - t0
        rss_end = (rss_mib(os.getpid()), rss_mib(sim.pid))
    finally:
        if ros is not None:
            ros.close()
        sim.terminate()
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
    print(f"| steps | steps/s | lost | mismatched | agent RSS MiB start/end | "
          f"sim_node RSS MiB start/end |\n|---:|---:|---:|---:|---|---|\n"
          f"| {args.steps:,} | {args.steps / wall:,.0f} | {lost} | {mismatched} | "
          f"{rss_start[0]:.1f} / {rss_end[0]:.1f} | {rss_start[1]:.1f} / {rss_end[1]:.1f} |")
    return 0 if lost == mismatched == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
