"""Benchmark: which physics timestep the dynamic arm can take, against a fine reference.

The dynamic arm's cost is its substeps (``SimConfig.timestep``; control period 0.6 s). This
steps the same random joint increments (uniform in [-1, 1] x pi/6, a reset every 100 steps)
through ``UR5eSim`` at each timestep, with the settle check every 20 ms of simulated time
whatever the timestep (``substeps_per_check`` = 20 ms / timestep), so only the integration
differs, and compares every step's end state with the reference run at the finest one:

- tool error: the largest and 99th-percentile distance (mm) of tool0 from the reference's
  tool0 after a step (Pinocchio FK of the true joint angles);
- settled: share of steps that settled within the control period; sim s: mean simulated
  seconds a step (the settle check ends a step at the first check within 1e-3 rad, so
  even a perfect integrator leaves ~1 mm between two timesteps' end states);
- unstable: MuJoCo's bad-acceleration warnings or a non-finite state (the run stops there);
- us/step: wall time of a step, and the speed-up over the default timestep.

A timestep is good enough when its tool error stays far below what the task resolves
(1 cm goals, 0.002 rad of reading noise ~ 2 mm at the tool) and it settles as often.

    .venv/bin/python benchmarks/bench_timestep.py [--steps 300] [--timesteps 0.5,1,2,4,5,10]
"""

from __future__ import annotations

import argparse
import datetime
import math
import time

import mujoco
import numpy as np

from pccl_msgs_py.contract import MAX_STEP_RAD
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.simulator import SimConfig, UR5eSim

CHECK_PERIOD_S = 0.02
"""Simulated time between two settle checks, the same at every timestep (the default's
5 substeps of 4 ms)."""
EPISODE_STEPS = 100


def run(timestep: float, actions: np.ndarray) -> dict:
    """Step ``actions`` (n, 6) at ``timestep``; the end joints of every step and the stats."""
    per_check = max(1, round(CHECK_PERIOD_S / timestep))
    sim = UR5eSim(SimConfig(mode="dynamic", timestep=timestep, substeps_per_check=per_check))
    ends, settled, sim_time, unstable = [], 0, 0.0, False
    t0 = time.perf_counter()
    for i, action in enumerate(actions):
        if i % EPISODE_STEPS == 0:
            sim.reset()
        report = sim.step(action)
        q = sim.joint_positions
        bad = sim.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        if bad or not np.all(np.isfinite(q)):
            unstable = True
            break
        ends.append(q)
        settled += int(report.settled)
        sim_time += report.sim_time
    wall = time.perf_counter() - t0
    n = max(len(ends), 1)
    return {"timestep": timestep, "per_check": per_check, "ends": np.array(ends),
            "settled": settled / n, "sim_s": sim_time / n,
            "unstable": unstable, "us_per_step": wall / n * 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="random steps per timestep")
    ap.add_argument("--timesteps", default="0.5,1,2,4,5,10",
                    help="timesteps in ms, comma-separated; the smallest is the reference")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    args = ap.parse_args()
    timesteps = sorted(float(t) / 1000.0 for t in args.timesteps.split(","))
    actions = np.random.default_rng(args.seed).uniform(-1, 1, (args.steps, 6)) * MAX_STEP_RAD
    kin = UR5eKinematics()
    default = SimConfig().timestep
    results = [run(dt, actions) for dt in timesteps]
    reference = results[0]
    ref_tool = np.array([kin.fk(q).position for q in reference["ends"]])
    base_us = next((r["us_per_step"] for r in results if math.isclose(r["timestep"], default)),
                   None)
    print(f"{datetime.datetime.now():%Y-%m-%d %H:%M}, {args.steps} random steps, reference "
          f"{timesteps[0] * 1000:g} ms, MuJoCo {mujoco.__version__}")
    print("| timestep ms | substeps/check | tool err max mm | tool err p99 mm | settled | "
          "sim s | unstable | us/step | speed-up |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |")
    for r in results:
        n = len(r["ends"])
        if n:
            tool = np.array([kin.fk(q).position for q in r["ends"]])
            err = np.linalg.norm(tool - ref_tool[:n], axis=1) * 1000.0
            err_max, err_p99 = f"{err.max():.3f}", f"{np.percentile(err, 99):.3f}"
        else:
            err_max = err_p99 = "-"
        speed = f"{base_us / r['us_per_step']:.2f}x" if base_us else "-"
        print(f"| {r['timestep'] * 1000:g} | {r['per_check']} | {err_max} | {err_p99} | "
              f"{r['settled']:.3f} | {r['sim_s']:.3f} | "
              f"{'yes' if r['unstable'] else 'no'} | {r['us_per_step']:.0f} | {speed} |")


if __name__ == "__main__":
    main()
