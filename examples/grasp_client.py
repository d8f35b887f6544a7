#!/usr/bin/env python3
"""Top-down and side grasp poses, as a grasp planner sends them, through ``serve``.

Draws ``--count`` top-down and ``--count`` side grasp poses above the table (seeded: the
goal sampler of the any-pose task, ``goals.top_down_fraction`` / ``side_fraction``: the
tool's approach axis within 15 degrees of straight down, or of horizontal pointing away
from the base, any roll; each pose reachable by a joint vector the closed-form IK found),
sends them on ``pccl/goal`` one after another, waits (bounded) for each
``pccl/reach_result`` and prints every result and a tally per approach:

    python examples/grasp_client.py [--count 4] [--seed 0] [--namespace /ns] [--timeout 60]

Start ``serve`` first (``serve --arm sim``, ``--standin`` for the noisy, lagging stand-in
arm, ``--reset-each-goal`` to reach each pose from the initial pose). The shipped policy
(the any-pose recipe) takes them all; a policy trained on the coupled-wrist task
(``--preset precise``) rejects most as outside its workspace: they need all six joints free.
Exit codes: 0 every goal got a result (reached, failed or rejected), 3 a result (or the
serve node) did not come in time. Needs rclpy and the project's pccl_agent (for the goal
sampler).
"""

from __future__ import annotations

import argparse
import sys

from diagnostic_msgs.msg import DiagnosticStatus
from push_and_grasp_client import (
    EXIT_OK,
    EXIT_TIMEOUT,
    Waypoint,
    add_client_arguments,
    reach_all,
    summary,
)

from pccl_agent.task.goals import GRASP_APPROACHES as APPROACHES
from pccl_agent.task.goals import grasp_goals


def grasp_poses(count: int, seed: int) -> list[Waypoint]:
    """``count`` poses of each approach, from the any-pose goal sampler (all joints free)."""
    poses = []
    for approach, goals in grasp_goals(count, seed).items():
        for i, goal in enumerate(goals):
            poses.append(Waypoint(approach, f"{approach} {i + 1}",
                                  tuple(round(float(q), 6) for q in goal.joint_positions),
                                  tuple(float(p) for p in goal.position),
                                  tuple(float(q) for q in goal.quat_xyzw)))
    return poses


def tally(rows: list[tuple[Waypoint, DiagnosticStatus | None]]) -> str:
    """'top-down: 3 of 4 reached, 1 rejected' per approach."""
    lines = []
    for approach in APPROACHES:
        mine = [r for w, r in rows if w.scenario == approach and r is not None]
        reached = sum(r.level == DiagnosticStatus.OK for r in mine)
        rejected = sum(r.level == DiagnosticStatus.ERROR for r in mine)
        lines.append(f"{approach}: {reached} of {len(mine)} reached, {rejected} rejected, "
                     f"{len(mine) - reached - rejected} not reached")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, allow_abbrev=False,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=4, help="poses per approach (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses (default 0)")
    add_client_arguments(parser)
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f"--count must be >= 1, got {args.count}")
    poses = grasp_poses(args.count, args.seed)
    rows = reach_all("grasp_client", args, poses)
    if rows is None:
        return EXIT_TIMEOUT
    print(summary(rows))
    print(tally(rows))
    if len(rows) < len(poses) or any(r is None for _, r in rows):
        print(f"grasp_client: no result within {args.timeout:g} s", file=sys.stderr)
        return EXIT_TIMEOUT
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
