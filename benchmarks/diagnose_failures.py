"""Diagnose where a trained policy's failed reaches end, and whether it is at rest there.

For each of N fresh goals (the evaluation's goal stream) the greedy policy reaches at
``--epsilon`` on the kinematic arm. A failed reach is classified by its last steps:

- *at rest*: the last ``--window`` steps moved no joint more than ``--rest-rad`` in all: the
  arm sits at a zero of the policy's action (a resting point of the closed loop) that is
  not the goal. Its distance from the goal is the policy's steady-state error.
- *at rest at a joint limit*: the same, with a joint within ``--rest-rad`` of its limit
  (the policy pushes into the limit, e.g. the elbow's +-pi, instead of going round).
- *moving*: still moving at the horizon (oscillating or drifting).

Prints a markdown table: counts, and for at-rest failures the median final position and
orientation error. This is how docs/benchmarks.md section 11 found that failures of the
step-scaled policies are resting points 2-5 cm off the goal rather than slow convergence.

    .venv/bin/python benchmarks/diagnose_failures.py --checkpoint RUN_DIR --epsilon 0.02
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="run folder or checkpoint.pt")
    p.add_argument("--epsilon", type=float, default=0.02, help="precision (m and rad)")
    p.add_argument("--episodes", type=int, default=100, help="goals (default 100)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (as evaluate)")
    p.add_argument("--window", type=int, default=10, help="last steps checked for rest")
    p.add_argument("--rest-rad", type=float, default=1e-3,
                   help="largest joint motion over the window that counts as at rest")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not (0 < args.epsilon < 1 and args.episodes > 0 and args.window > 0):
        print("diagnose_failures: need 0 < --epsilon < 1, --episodes > 0, --window > 0",
              file=sys.stderr)
        return 2
    from pccl_agent.policy import load_policy
    from pccl_agent.rollout import reach_steps
    from pccl_agent.trainer import EVAL_SEED_OFFSET
    from pccl_msgs_py.contract import POSITION_LIMITS
    from pccl_sim_bridge.goal_sampler import GoalSampler
    from pccl_sim_bridge.inproc_arm import InProcessArm
    from pccl_sim_bridge.kinematics import UR5eKinematics
    from pccl_sim_bridge.simulator import SimConfig

    policy = load_policy(args.checkpoint)
    task = policy.task
    kinematics = UR5eKinematics()
    sampler = GoalSampler(policy.config.goals, kinematics, seed=args.seed + EVAL_SEED_OFFSET)
    arm = InProcessArm(SimConfig(mode="kinematic"), kinematics)
    succeeded, resting, at_limit, moving = 0, [], [], []
    for _ in range(args.episodes):
        goal = sampler.sample()
        desired7 = np.concatenate([goal.position, goal.quat_xyzw])
        records = list(reach_steps(task, lambda obs: policy.agent.act(obs, explore=False), arm,
                                   arm.reset(), desired7, args.epsilon,
                                   task.config.max_steps))
        if records[-1].success:
            succeeded += 1
            continue
        joints = np.array([r.next_state.joint_positions for r in records[-args.window:]])
        errors = tuple(float(d) for d in task.distances(records[-1].achieved7, desired7))
        motion = float(np.abs(joints - joints[-1]).max()) if len(joints) > 1 else np.inf
        margin = np.minimum(joints[-1] - POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1] - joints[-1])
        if motion > args.rest_rad:
            moving.append(errors)
        elif margin.min() <= args.rest_rad:
            at_limit.append(errors)
        else:
            resting.append(errors)

    def median(values: list[tuple[float, float]], i: int) -> str:
        return f"{statistics.median(v[i] for v in values):.3f}" if values else ""

    print(f"{args.checkpoint}, epsilon {args.epsilon:g}, {args.episodes} goals:\n")
    print("| outcome | reaches | median final pos err m | median final orient err rad |")
    print("|---|---:|---:|---:|")
    print(f"| success | {succeeded} | | |")
    print(f"| failed, at rest | {len(resting)} | {median(resting, 0)} | {median(resting, 1)} |")
    print(f"| failed, at rest at a joint limit | {len(at_limit)} | {median(at_limit, 0)} | "
          f"{median(at_limit, 1)} |")
    print(f"| failed, still moving | {len(moving)} | {median(moving, 0)} | {median(moving, 1)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
