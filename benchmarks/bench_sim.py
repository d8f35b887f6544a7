"""Benchmark: in-process step rate of the simulated UR5e, as the trainer pays it.

Two variants in each of kinematic and dynamic mode: ``InProcessArm.step`` (simulator plus
Pinocchio FK of tool0, i.e. the trainer's in-process transport) and bare ``UR5eSim.step``;
a third in dynamic mode, ``DynamicArms.step`` of ten arms (one MuJoCo model, one
``mujoco.batch`` step per settle check for every arm still moving: what the trainer's
ten dynamic arms pay), counted in arm-steps.
Actions are uniform in [-1, 1] * pi/6 (drawn up front), with a reset every 100 steps (resets
are timed too: the trainer pays them). Variants run in interleaved rounds so a noisy
neighbour hits all alike; the table reports the median round. Dynamic mode also reports
simulated seconds per step, the settled fraction, and how much of the wall time the bare
``mj_step`` calls alone would take (the physics share).

Goals (docs/benchmarks.md): kinematic >= 10,000 steps/s, dynamic >= 1,000 steps/s.

    .venv/bin/python benchmarks/bench_sim.py
    .venv/bin/python benchmarks/bench_sim.py --kinematic-steps 50000 --dynamic-steps 5000
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from pccl_msgs_py.contract import MAX_STEP_RAD
from pccl_sim_bridge.dynamic_arms import DynamicArms
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.simulator import SimConfig, UR5eSim

EPISODE_STEPS = 100
ARM = "InProcessArm.step (sim + FK)"
BARE = "UR5eSim.step (bare)"
BATCH = "DynamicArms.step (10 arms, bare)"
BATCH_ARMS = 10
GOALS = {"kinematic": 10_000.0, "dynamic": 1_000.0}


@dataclass
class Stats:
    steps: int = 0
    sim_time: float = 0.0
    settled: int = 0
    substeps: int = 0


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"MuJoCo {mujoco.__version__}")


def make_runner(kind: str, mode: str, actions: np.ndarray
                ) -> tuple[Callable[[int], Stats], UR5eSim]:
    """A function running n steps (resetting every EPISODE_STEPS) and the sim it drives."""
    config = SimConfig(mode=mode)
    arm = InProcessArm(config) if kind == ARM else None
    sim = arm.sim if arm is not None else UR5eSim(config)
    step = arm.step if arm is not None else sim.step
    reset = arm.reset if arm is not None else sim.reset
    dynamic = mode == "dynamic"
    chunk, dt = config.substeps_per_check, config.timestep
    position = {"i": 0}

    def run(n: int) -> Stats:
        stats = Stats(steps=n)
        i = position["i"]
        for _ in range(n):
            if i % EPISODE_STEPS == 0:
                reset()
            out = step(actions[i % len(actions)])
            i += 1
            if dynamic:
                report = arm.last_report if arm is not None else out
                stats.sim_time += report.sim_time
                stats.settled += report.settled
                stats.substeps += round(report.sim_time / (dt * chunk)) * chunk
        position["i"] = i
        return stats

    return run, sim


def make_batch_runner(actions: np.ndarray) -> Callable[[int], Stats]:
    """n arm-steps of ten dynamic arms in lockstep, every arm on its own action stream (the
    same actions as the one-arm variants, dealt out in turn), all reset every EPISODE_STEPS."""
    arms = DynamicArms(SimConfig(mode="dynamic"), BATCH_ARMS)
    every = np.arange(BATCH_ARMS)
    position = {"i": 0}

    def run(n: int) -> Stats:
        stats = Stats(steps=n // BATCH_ARMS * BATCH_ARMS)
        substeps = arms.substeps_run
        i = position["i"]
        for _ in range(n // BATCH_ARMS):
            if i % EPISODE_STEPS == 0:
                arms.reset(every)
            rows = (i * BATCH_ARMS + every) % len(actions)
            arms.step(every, actions[rows])
            i += 1
        position["i"] = i
        stats.substeps = arms.substeps_run - substeps
        return stats

    return run


def physics_us_per_substep(sim: UR5eSim, n: int = 20_000) -> float:
    """Wall time of one bare mj_step substep (in chunks, as the simulator calls it)."""
    model, data = sim.model, mujoco.MjData(sim.model)
    data.qpos[:] = sim.config.initial_pose
    data.ctrl[:] = sim.config.initial_pose
    chunk = sim.config.substeps_per_check
    t0 = time.perf_counter()
    for _ in range(n // chunk):
        mujoco.mj_step(model, data, nstep=chunk)
    return (time.perf_counter() - t0) / (n // chunk * chunk) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kinematic-steps", type=int, default=100_000,
                    help="steps per kinematic variant, split over the rounds")
    ap.add_argument("--dynamic-steps", type=int, default=10_000,
                    help="steps per dynamic variant, split over the rounds")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    ap.add_argument("--action-scale", type=float, default=1.0,
                    help="actions uniform in [-1, 1] * pi/6 * this (default 1; e.g. 0.05 "
                         "for the small steps a policy takes near its goals)")
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    if not 0 < args.action_scale <= 1:
        ap.error(f"--action-scale must be in (0, 1], got {args.action_scale}")
    actions = rng.uniform(-1.0, 1.0, (10_000, 6)) * MAX_STEP_RAD * args.action_scale
    kinds = (ARM, BARE)
    runners: dict[tuple[str, str], tuple[Callable[[int], Stats], UR5eSim | None]] = {}
    for mode in ("kinematic", "dynamic"):
        for kind in kinds:
            runners[(mode, kind)] = make_runner(kind, mode, actions)
    runners[("dynamic", BATCH)] = (make_batch_runner(actions), None)
    per_round = {"kinematic": max(1, args.kinematic_steps // args.rounds),
                 "dynamic": max(1, args.dynamic_steps // args.rounds)}

    for (mode, _), (run, _) in runners.items():  # warm-up
        run(min(per_round[mode], 200))
    rates: dict[tuple[str, str], list[float]] = {key: [] for key in runners}
    totals: dict[tuple[str, str], Stats] = {key: Stats() for key in runners}
    for _ in range(args.rounds):
        for key, (run, _) in runners.items():
            t0 = time.perf_counter()
            stats = run(per_round[key[0]])
            elapsed = time.perf_counter() - t0
            rates[key].append(stats.steps / elapsed)
            total = totals[key]
            total.steps += stats.steps
            total.sim_time += stats.sim_time
            total.settled += stats.settled
            total.substeps += stats.substeps

    substep_us = physics_us_per_substep(runners[("dynamic", kinds[1])][1])
    load = os.getloadavg()
    print(f"machine: {machine_line()}; load avg {load[0]:.2f} (at end); "
          f"{datetime.date.today().isoformat()}")
    print(f"{args.rounds} interleaved rounds; actions uniform in [-1, 1] * pi/6 * "
          f"{args.action_scale:g}, seed "
          f"{args.seed}; reset every {EPISODE_STEPS} steps (timed)\n")
    print("| mode | variant | steps/s (median round) | best round | us/step | goal |")
    print("|---|---|---:|---:|---:|---|")
    for (mode, kind), vals in rates.items():
        med = statistics.median(vals)
        verdict = "met" if med >= GOALS[mode] else "MISSED"
        print(f"| {mode} | {kind} | {med:,.0f} | {max(vals):,.0f} | {1e6 / med:.1f} | "
              f">= {GOALS[mode]:,.0f}: {verdict} |")
    print("\n| dynamic mode | InProcessArm | UR5eSim | DynamicArms (10) |")
    print("|---|---:|---:|---:|")
    dyn = [totals[("dynamic", k)] for k in (*kinds, BATCH)]
    dyn_rates = [statistics.median(rates[("dynamic", k)]) for k in (*kinds, BATCH)]
    print("| mean simulated s per step | " + " | ".join(
        f"{t.sim_time / t.steps:.4f}" for t in dyn[:2]) + " | |")
    print("| settled fraction | " + " | ".join(
        f"{t.settled / t.steps:.4f}" for t in dyn[:2]) + " | |")
    print("| mean physics substeps per step | " + " | ".join(
        f"{t.substeps / t.steps:.1f}" for t in dyn) + " |")
    print("| physics share of wall time (substeps x bare mj_step) | " + " | ".join(
        f"{t.substeps / t.steps * substep_us * r / 1e6:.0%}" for t, r in zip(
            dyn, dyn_rates, strict=True)) + " |")
    print(f"\nbare mj_step: {substep_us:.2f} us per substep "
          f"({1e6 / substep_us:,.0f} substeps/s)")
    print(f"(steps per variant: kinematic {per_round['kinematic'] * args.rounds:,}, dynamic "
          f"{per_round['dynamic'] * args.rounds:,}; {math.pi / 6:.4f} rad max step)")


if __name__ == "__main__":
    main()
