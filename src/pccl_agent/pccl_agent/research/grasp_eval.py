"""``grasp_eval``: a policy as ``serve`` runs it, on top-down and side grasp poses, judged on
where the tool really is.

``serve`` and ``examples/grasp_client.py`` report each reach on the arm's readings, which is
all a real arm gives. On the simulated stand-in (``config.REAL_ROBOT_STANDIN``: dynamic arm,
0.002 rad reading noise, 50 ms dead time) the true pose is known: this reaches the grasp
client's poses (``task.goals.grasp_goals``, same count and seed) with serve's own loop
(``serving.Reacher``, the policy's aim included) in process, and counts a pose reached when
the true final pose is within epsilon. Both ways serve runs: each pose from the initial
pose (``--reset-each-goal``) and chained from wherever the last one ended.

    python -m pccl_agent.research.grasp_eval [--checkpoint RUN] [--count 100] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, sigterm_as_interrupt

ARMS = ("standin", "kinematic")
SIM_SEED = 7
"""The stand-in's noise stream (any fixed seed: results are reproducible per seed)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="grasp_eval", description=__doc__, allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default=None, metavar="RUN_DIR|FILE.pt",
                   help="a run folder, run record or checkpoint (default: the shipped policy)")
    p.add_argument("--count", type=int, default=100,
                   help="poses of each approach (default 100)")
    p.add_argument("--seed", type=int, default=0,
                   help="pose seed, as examples/grasp_client.py --seed (default 0)")
    p.add_argument("--epsilon", type=float, default=None,
                   help="tolerance, m and rad (default: the run's e_m)")
    p.add_argument("--arm", choices=ARMS, default="standin",
                   help="the stand-in (default) or the kinematic arm")
    p.add_argument("--json", metavar="OUT.json", help="also write the results")
    return p


def reach_all(policy: Any, goals: dict[str, list], arm: Any, epsilon: float,
              reset_each_goal: bool) -> dict[str, dict[str, Any]]:
    """Per approach: poses, reached on the true pose, reached on the readings, mean steps."""
    from pccl_agent.serving.reacher import Reacher

    task = policy.task
    reacher = Reacher(policy, arm, reset_each_goal=reset_each_goal)
    true_pose = getattr(arm, "true_tool_pose7", None)
    out = {}
    for approach, approach_goals in goals.items():
        truly, on_readings, steps = 0, 0, []
        for goal in approach_goals:
            desired7 = np.concatenate([goal.position, goal.quat_xyzw])
            outcome = reacher.reach(desired7, epsilon)
            final7 = true_pose() if true_pose is not None else task.pose7(outcome.final_state)
            d_pos, d_orient = task.distances(final7, desired7)
            truly += int(d_pos <= epsilon and d_orient <= epsilon)
            on_readings += int(outcome.success)
            steps.append(outcome.steps)
        out[approach] = {"poses": len(approach_goals), "reached": truly,
                         "reached_on_readings": on_readings,
                         "mean_steps": float(np.mean(steps))}
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.count < 1 or args.seed < 0:
        print("grasp_eval: --count must be >= 1 and --seed >= 0", file=sys.stderr)
        return EXIT_USAGE
    if args.epsilon is not None and not (math.isfinite(args.epsilon) and args.epsilon > 0):
        print(f"grasp_eval: --epsilon must be > 0, got {args.epsilon}", file=sys.stderr)
        return EXIT_USAGE

    from pccl_agent.config import REAL_ROBOT_STANDIN as STANDIN
    from pccl_agent.serving.shipped import shipped_policy_dir
    from pccl_agent.task.goals import grasp_goals
    from pccl_agent.training.checkpoint import CheckpointError
    from pccl_agent.training.policy import load_policy
    from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm
    from pccl_sim_bridge.kinematics import UR5eKinematics

    try:
        policy = load_policy(shipped_policy_dir() if args.checkpoint is None
                             else args.checkpoint)
    except (CheckpointError, FileNotFoundError) as exc:
        print(f"grasp_eval: cannot load the policy: {exc}", file=sys.stderr)
        return EXIT_USAGE
    epsilon = policy.final_precision if args.epsilon is None else float(args.epsilon)
    kinematics = UR5eKinematics()
    goals = grasp_goals(args.count, args.seed, kinematics)
    noisy = args.arm == "standin"
    results: dict[str, Any] = {}
    try:
        with sigterm_as_interrupt():
            for mode, reset in (("reset_each_goal", True), ("chained", False)):
                sim = inprocess_sim_config(
                    STANDIN["arm_mode"] if noisy else "kinematic", SIM_SEED,
                    position_noise_std=STANDIN["position_noise_std"] if noisy else 0.0,
                    actuation_delay_s=STANDIN["actuation_delay_s"] if noisy else 0.0)
                arm = make_inprocess_arm(sim, kinematics)
                try:
                    arm.reset()
                    results[mode] = reach_all(policy, goals, arm, epsilon, reset)
                finally:
                    arm.close()
                for approach, r in results[mode].items():
                    print(f"{mode:15s} {approach:8s}: {r['reached']} of {r['poses']} reached "
                          f"(true pose), {r['reached_on_readings']} on the readings, "
                          f"{r['mean_steps']:.1f} steps", flush=True)
    except KeyboardInterrupt:
        print("grasp_eval: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{policy.checkpoint_path} (epoch {policy.epoch}), arm {args.arm}, epsilon "
          f"{epsilon:g}, aiming at {policy.task.aim(epsilon):g}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "checkpoint": str(policy.checkpoint_path), "epoch": policy.epoch,
            "arm": args.arm, "count": args.count, "seed": args.seed, "epsilon": epsilon,
            "aim_fraction": policy.config.task.aim_fraction, "results": results},
            indent=2) + "\n")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
