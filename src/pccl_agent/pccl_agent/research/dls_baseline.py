"""``dls_baseline``: the model-based references the learned policies must beat, on their goals.

Two controllers that need no training, run through the task's own action path (the same
step scale, clamping, horizon and success test as the policies), from the same start pose,
on the same evaluation goals and simulator seeds as a grid run's final evaluations
(``evaluate --seed SEED``):

- ``--controller dls`` (default), damped least squares (resolved rate): every control step
  the damped least-squares step towards the goal from the arm's own Jacobian
  (``pccl_sim_bridge.jacobian``). Where it fails it stops at a joint limit or in a local
  minimum of the pose error (another inverse-kinematics branch was needed).
- ``--controller ik``, closed-form IK then a straight joint-space route: every control step
  the step to the goal's in-limit IK solution nearest the arm (``ReachTask.ik_step``), the
  input that ``task.ik_step_features`` gives a policy. What a policy with that input adds
  is what it does better than this.

    python -m pccl_agent.research.dls_baseline --row NAME --seeds 10-19 --json OUT.json

``--row`` names an ablation row (``experiments --list``), whose task and goal distribution
are used; the default is the any-pose recipe's (all six joints free, a quarter top-down
and a quarter side grasps); ``UNIFORM_ANY_POSE_ROW`` has goals uniform in joint space.
Each seed is evaluated on the kinematic arm and on the dynamic stand-in
(``grids.REAL_ROBOT_STANDIN``) at the ladder. ``--aim-fraction F`` makes a reach for
epsilon stop on a reading within F x epsilon and still be judged at epsilon, as the
shipped policies do (``task.aim_fraction``; default: the row's).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from pccl_agent.research.recipes import ANY_POSE_ROW
from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, sigterm_as_interrupt

UNIFORM_ANY_POSE_ROW = "precise-gain-0.25+log-reward+any-pose+arms-10"
"""The any-pose task with goals uniform in joint space only (no grasp-approach share)."""
DEFAULT_DAMPING = 0.05
"""Damping of the least-squares step: 0.05 reached 85 of 100 any-pose goals at 1 cm on the
kinematic arm, seed 0 (0.01-0.2 measured with the same goals)."""


CONTROLLERS = ("dls", "ik")
"""``--controller`` choices: damped least squares, or closed-form IK and a joint-space route."""


class ModelController:
    """An ``agent`` with the learned policies' ``act`` signature: the action is one of the
    task's model-based inputs (``ReachTask.jacobian_step`` or ``ReachTask.ik_step``), which
    is by construction the action that makes that step under the task's step scale."""

    def __init__(self, task: Any, controller: str) -> None:
        self.task = task
        self._step = task.jacobian_step if controller == "dls" else task.ik_step

    def act(self, obs: np.ndarray, explore: bool = False,
            rng: np.random.Generator | None = None) -> np.ndarray:
        return self._step(*self.task.state_and_goal(obs))


class ModelPolicy:
    """What ``evaluate.evaluate_policy`` runs: a task and an agent acting in it."""

    def __init__(self, config: Any, damping: float, controller: str = "dls") -> None:
        from pccl_agent.task.reach import ReachTask

        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got '{controller}'")
        task_config = config.task
        task_config.jacobian_damping = damping
        self.task = ReachTask(task_config)
        self.agent = ModelController(self.task, controller)


def row_config(row: str, seed: int) -> Any:
    """The resolved training config of ablation row ``row`` at ``seed``: its task and goals."""
    from pccl_agent.apps.train import build_parser, resolve_config
    from pccl_agent.research.grids import RunSpec
    from pccl_agent.research.recipes import ABLATIONS

    if row not in ABLATIONS:
        raise ValueError(f"unknown row '{row}'; see experiments --list")
    reward, curriculum, sets = ABLATIONS[row]
    spec = RunSpec(row, reward, curriculum, seed, 1500, 50, sets)
    return resolve_config(build_parser().parse_args(spec.train_args(Path("unused"))))


def evaluate_seed(row: str, seed: int, episodes: int, damping: float,
                  ladder: list[float], controller: str = "dls",
                  aim_fraction: float | None = None) -> dict[str, list[dict[str, Any]]]:
    """Both arms' ladder for the goals that ``evaluate --seed SEED`` gives a run of ``row``,
    aiming at ``aim_fraction`` x epsilon (default: the row's ``task.aim_fraction``)."""
    config = row_config(row, seed)
    if aim_fraction is not None:
        config.task.aim_fraction = aim_fraction
        config.task.validate()
    return evaluate_on_row_goals(ModelPolicy(config, damping, controller), config, seed,
                                 episodes, ladder)


def evaluate_on_row_goals(policy: Any, config: Any, seed: int, episodes: int,
                          ladder: list[float]) -> dict[str, list[dict[str, Any]]]:
    """``policy`` (a ``task`` and an ``agent``) on the evaluation goals and simulator seeds
    of seed ``seed`` of a run with ``config``, on the kinematic arm and the stand-in."""
    from pccl_agent.apps.evaluate import evaluate_policy
    from pccl_agent.research.grids import REAL_ROBOT_STANDIN
    from pccl_agent.task.goals import GoalSampler
    from pccl_agent.training.trainer import EVAL_SEED_OFFSET, seeds_for
    from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm
    from pccl_sim_bridge.kinematics import UR5eKinematics

    kinematics = UR5eKinematics()
    sampler = GoalSampler(config.goals, kinematics, seed=seed + EVAL_SEED_OFFSET)
    goals = [sampler.sample() for _ in range(episodes)]
    arms = {"kinematic": inprocess_sim_config("kinematic", seeds_for(seed)["sim"]),
            "standin": inprocess_sim_config(
                REAL_ROBOT_STANDIN["arm_mode"], seeds_for(seed)["sim"],
                position_noise_std=REAL_ROBOT_STANDIN["position_noise_std"],
                actuation_delay_s=REAL_ROBOT_STANDIN["actuation_delay_s"])}
    out = {}
    for name, sim_config in arms.items():
        arm = make_inprocess_arm(sim_config, kinematics)
        try:
            out[name] = [asdict(r) for r in evaluate_policy(policy, goals, arm, ladder)]
        finally:
            arm.close()
    return out


def parse_seeds(text: str) -> list[int]:
    """'10-19' or '0,3,5' -> the seeds; ValueError naming the bad part."""
    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        if not first.isdigit() or (dash and not last.isdigit()):
            raise ValueError(f"bad seed list '{text}': use '10-19' or '0,3,5'")
        seeds += list(range(int(first), int(last) + 1)) if dash else [int(first)]
    return seeds


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dls_baseline", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--row", default=ANY_POSE_ROW, help=f"ablation row (default {ANY_POSE_ROW})")
    p.add_argument("--seeds", default="0", help="evaluation seeds, '10-19' or '0,3' (default 0)")
    p.add_argument("--episodes", type=int, default=100, help="goals per seed (default 100)")
    p.add_argument("--controller", choices=CONTROLLERS, default="dls",
                   help="dls: damped least squares; ik: closed-form IK and a joint-space "
                        "route (default dls)")
    p.add_argument("--damping", type=float, default=DEFAULT_DAMPING,
                   help=f"least-squares damping (default {DEFAULT_DAMPING}; dls only)")
    p.add_argument("--aim-fraction", type=float, default=None, metavar="F",
                   help="stop a reach on a reading within F x epsilon, judged at epsilon "
                        "(0 < F <= 1; default: the row's task.aim_fraction)")
    p.add_argument("--json", metavar="OUT.json", help="also write the per-seed results")
    return p


def main(argv: list[str] | None = None) -> int:
    from pccl_agent.apps.evaluate import DEFAULT_LADDER

    args = build_parser().parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        if args.episodes < 1 or not args.damping > 0:
            raise ValueError("--episodes must be >= 1 and --damping > 0")
        if args.aim_fraction is not None and not 0 < args.aim_fraction <= 1:  # refuses NaN
            raise ValueError(f"--aim-fraction must be in (0, 1], got {args.aim_fraction}")
        aim = row_config(args.row, seeds[0]).task.aim_fraction
        aim = aim if args.aim_fraction is None else args.aim_fraction
    except ValueError as exc:
        print(f"dls_baseline: {exc}", file=sys.stderr)
        return EXIT_USAGE
    ladder = list(DEFAULT_LADDER)
    results: dict[int, dict[str, list[dict[str, Any]]]] = {}
    try:
        with sigterm_as_interrupt():
            for seed in seeds:
                results[seed] = evaluate_seed(args.row, seed, args.episodes, args.damping,
                                              ladder, args.controller, aim)
                rates = {arm: " ".join(f"{r['success_rate']:.2f}" for r in rungs)
                         for arm, rungs in results[seed].items()}
                print(f"seed {seed}: kinematic {rates['kinematic']} | stand-in "
                      f"{rates['standin']}  (success at {ladder})", flush=True)
    except KeyboardInterrupt:
        print("dls_baseline: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    for arm in ("kinematic", "standin"):
        means = [statistics.fmean(results[s][arm][i]["success_rate"] for s in seeds)
                 for i in range(len(ladder))]
        print(f"mean over {len(seeds)} seeds, {arm}: "
              + ", ".join(f"{e:g}: {m:.3f}" for e, m in zip(ladder, means, strict=True)))
    if args.json:
        Path(args.json).write_text(json.dumps({"row": args.row, "controller": args.controller,
                                               "damping": args.damping,
                                               "aim_fraction": aim,
                                               "episodes": args.episodes, "ladder": ladder,
                                               "seeds": results}, indent=2))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
