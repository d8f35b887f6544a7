"""Diagnose where a trained policy's failed reaches end, and whether it is at rest there.

For each of N fresh goals (the evaluation's goal stream) the greedy policy reaches at
``--epsilon`` on the kinematic arm. A failed reach is classified by its last steps:

- *at rest*: the last ``--window`` steps moved no joint more than ``--rest-rad`` in all: the
  arm sits at a zero of the policy's action (a resting point of the closed loop) that is
  not the goal. Its distance from the goal is the policy's steady-state error.
- *at rest at a joint limit*: the same, with a joint within ``--rest-rad`` of its limit
  (the policy pushes into the limit, e.g. the elbow's +-pi, instead of going round).
- *moving*: still moving at the horizon (oscillating or drifting).

For every failure it also asks whether the goal can be reached from where the reach ended:
damped least squares on the 6-D pose error, over the joints the policy drives (five with
the paper's wrist coupling, six without) and within the joint limits. If that descent
gets within ``--epsilon`` the failure is the policy's imprecision; if not, the reach ended
in a local minimum of the pose error (with the coupling, another inverse-kinematics branch
can have a residual error no coupled motion removes), which no amount of fine control fixes.

Prints a markdown table: counts, how many of them local descent rescues, and the median
final position and orientation error; with the coupling, also how many goals lie on its
first (discontinuous) branch and how many of those were reached, and how many failed
reaches chattered across the branch boundary (crossed it twice or more) with how far
wrist_1 lagged its coupled angle. Latest figures: docs/benchmarks.md, "Failure anatomy"
(this is how the failures of the step-scaled policies were found to be resting points
2-5 cm off the goal rather than slow convergence).

    .venv/bin/python benchmarks/diagnose_failures.py --checkpoint RUN_DIR --epsilon 0.02
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np


def descent_reaches(kinematics, task, joints: np.ndarray, desired7: np.ndarray,
                    epsilon: float, iterations: int = 300) -> bool:
    """True when damped least squares from ``joints`` (6,) gets the tool within
    ``epsilon`` of ``desired7`` (m and rad) moving only the joints the task drives."""
    from pccl_agent.task.wrist import couple_wrist
    from pccl_msgs_py.contract import POSITION_LIMITS

    coupled = task.config.wrist_coupling
    rule = task.config.wrist_coupling_rule
    driven = [0, 1, 2, 4, 5] if coupled else list(range(6))
    goal_vec = task.encode_pose(desired7)
    padding = np.zeros(task.state_dim - task.goal_dim)

    def arm_joints(q: np.ndarray) -> np.ndarray:
        q = np.clip(q, POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1])
        return couple_wrist(q, rule=rule) if coupled else q

    def tool7(q: np.ndarray) -> np.ndarray:
        pose = kinematics.fk(arm_joints(q))
        return np.concatenate([pose.position, pose.quat_xyzw])

    def error6(q: np.ndarray) -> np.ndarray:
        return task.goal_error(np.concatenate([task.encode_pose(tool7(q)), padding]), goal_vec)

    q = arm_joints(np.asarray(joints, dtype=np.float64))
    for _ in range(iterations):
        error = error6(q)
        jacobian = np.empty((6, len(driven)))
        for column, joint in enumerate(driven):
            nudged = q.copy()
            nudged[joint] += 1e-6
            jacobian[:, column] = (error6(nudged) - error) / 1e-6
        step = np.linalg.solve(jacobian.T @ jacobian + 1e-4 * np.eye(len(driven)),
                               -jacobian.T @ error)
        q[driven] += np.clip(step, -0.05, 0.05)
        q = arm_joints(q)
    d_pos, d_orient = task.distances(tool7(q), desired7)
    return bool(d_pos <= epsilon and d_orient <= epsilon)


def branch_crossings(joints: np.ndarray) -> int:
    """How often a joint path (n, 6) crosses the coupling's branch boundary."""
    from pccl_agent.task.wrist import on_first_branch

    sides = np.atleast_1d(on_first_branch(joints)).astype(np.int8)
    return int(np.count_nonzero(np.diff(sides)))


def wrist_lag(joints: np.ndarray, rule: str = "paper") -> np.ndarray:
    """(n,) rad: how far wrist_1 is from the coupled angle (coupling ``rule``) of each
    joint vector (n, 6)."""
    from pccl_agent.task.wrist import coupled_wrist_1

    return np.abs(joints[:, 3] - coupled_wrist_1(joints[:, 1], joints[:, 2], rule))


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
    from pccl_agent.task.goals import GoalSampler
    from pccl_agent.task.wrist import on_first_branch
    from pccl_agent.training.policy import load_policy
    from pccl_agent.training.rollout import reach_steps
    from pccl_agent.training.trainer import EVAL_SEED_OFFSET
    from pccl_msgs_py.contract import POSITION_LIMITS
    from pccl_sim_bridge.inproc_arm import InProcessArm
    from pccl_sim_bridge.kinematics import UR5eKinematics
    from pccl_sim_bridge.simulator import SimConfig

    policy = load_policy(args.checkpoint)
    task = policy.task
    kinematics = UR5eKinematics()
    sampler = GoalSampler(policy.config.goals, kinematics, seed=args.seed + EVAL_SEED_OFFSET)
    arm = InProcessArm(SimConfig(mode="kinematic"), kinematics)
    succeeded, resting, at_limit, moving = 0, [], [], []
    chatter, lags = [], []  # per failed reach: boundary crossings, largest wrist_1 lag
    first_branch = [0, 0]  # goals on the coupling's first branch: drawn, reached
    for _ in range(args.episodes):
        goal = sampler.sample()
        desired7 = np.concatenate([goal.position, goal.quat_xyzw])
        records = list(reach_steps(task, lambda obs: policy.agent.act(obs, explore=False), arm,
                                   arm.reset(), desired7, args.epsilon,
                                   task.config.max_steps))
        if policy.config.goals.wrist_coupling and on_first_branch(goal.joint_positions):
            first_branch[0] += 1
            first_branch[1] += int(records[-1].success)
        if records[-1].success:
            succeeded += 1
            continue
        if policy.config.task.wrist_coupling:
            path = np.array([r.next_state.joint_positions for r in records])
            chatter.append(branch_crossings(path))
            lags.append(float(wrist_lag(path, task.config.wrist_coupling_rule).max()))
        joints = np.array([r.next_state.joint_positions for r in records[-args.window:]])
        errors = tuple(float(d) for d in task.distances(records[-1].achieved7, desired7))
        motion = float(np.abs(joints - joints[-1]).max()) if len(joints) > 1 else np.inf
        margin = np.minimum(joints[-1] - POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1] - joints[-1])
        outcome = (*errors, descent_reaches(kinematics, task, joints[-1], desired7,
                                            args.epsilon))
        if motion > args.rest_rad:
            moving.append(outcome)
        elif margin.min() <= args.rest_rad:
            at_limit.append(outcome)
        else:
            resting.append(outcome)

    def median(values: list[tuple[float, float, bool]], i: int) -> str:
        return f"{statistics.median(v[i] for v in values):.3f}" if values else ""

    print(f"{args.checkpoint}, epsilon {args.epsilon:g}, {args.episodes} goals:\n")
    print("| outcome | reaches | of them reachable by local descent | median final pos err m "
          "| median final orient err rad |")
    print("|---|---:|---:|---:|---:|")
    print(f"| success | {succeeded} | | | |")
    for label, rows in (("failed, at rest", resting),
                        ("failed, at rest at a joint limit", at_limit),
                        ("failed, still moving", moving)):
        rescued = sum(1 for row in rows if row[2])
        print(f"| {label} | {len(rows)} | {rescued} | {median(rows, 0)} | {median(rows, 1)} |")
    if policy.config.goals.wrist_coupling:
        rule = policy.config.goals.wrist_coupling_rule
        where = ("on the coupling's first branch" if rule == "paper" else
                 "where the paper's coupling would take its first branch (this run: 'planar')")
        print(f"\nGoals {where} (|pi/2 + shoulder_lift| + elbow >= pi): {first_branch[0]}, "
              f"reached {first_branch[1]}.")
    if chatter:
        chattered = [lag for n, lag in zip(chatter, lags, strict=True) if n >= 2]
        over_those = f"{statistics.median(chattered):.2f} rad" if chattered else "-"
        print(f"Failed reaches that crossed the branch boundary twice or more (chatter): "
              f"{len(chattered)} of {len(chatter)}; largest wrist_1 lag behind its coupled "
              f"angle, median over those: {over_those} (over all failed reaches: "
              f"{statistics.median(lags):.2f} rad).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
