"""``evaluate``: the greedy policy of a training run on fresh goals, at a ladder of precisions.

Runs the trained actor without exploration on the in-process simulator, N goals per
precision (the same N goals for every precision), and reports for each epsilon the success
rate, the mean and median final position error (m) and orientation error (rad), and the
mean number of steps of the successful episodes. An episode asks the policy for the
run's aim (``task.aim_fraction`` x epsilon: its epsilon input and the stop test, 1 x by
default, as in training) and ends at the first reading within it; success and errors are
judged at epsilon on the final pose. With sensor noise (--position-noise-std) the policy
acts on noisy readings, but success and errors are judged on the tool's true pose.

Goals come from the run's goal sampler config with the seed stream the trainer evaluates
on (seed + 1000003): with --seed equal to the run's seed, --episodes equal to its
eval_goals, --epsilon its e_m, the run's arm mode, no joint noise and an aim fraction of
1, the success rate is the run's last eval_success.

With --record-bag DIR every episode is also written to a rosbag2 MCAP recording (joint
states, tool pose, goal, commands, epsilon and reach results, on the episode's own time: one
control period a step) that ``ros2 bag``, Foxglove and ``viewer --bag`` open.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pccl_agent.config import ARM_MODES
from pccl_agent.training.checkpoint import CheckpointError
from pccl_msgs_py.bags import BagError, check_new_bag
from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, sigterm_as_interrupt

DEFAULT_LADDER = (0.01, 0.02, 0.05, 0.10)


@dataclass
class RungResult:
    """The policy at one precision over all goals."""

    epsilon: float
    episodes: int
    successes: int
    success_rate: float
    mean_pos_err: float
    median_pos_err: float
    mean_orient_err: float
    median_orient_err: float
    mean_steps_to_success: float | None
    """Mean episode length of the successful episodes; None when none succeeded."""


def parse_epsilons(text: str) -> list[float]:
    """'0.01,0.02' -> [0.01, 0.02]; '' or 'none' -> []. ValueError names a bad entry."""
    if text.strip().lower() in ("", "none"):
        return []
    values = []
    for item in text.split(","):
        try:
            value = float(item)
        except ValueError:
            raise ValueError(f"ladder entry '{item.strip()}' is not a number") from None
        values.append(check_epsilon(value))
    return values


def check_epsilon(value: float) -> float:
    """``value`` if it is a usable precision (finite, > 0), else ValueError."""
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"epsilon must be a finite number > 0, got {value}")
    return float(value)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="evaluate",
        allow_abbrev=False,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: evaluate --checkpoint runs/my-run --episodes 100 --json eval.json\n"
               "Exit codes: 0 done, 2 bad arguments or an unusable checkpoint/config, "
               "130 stopped by SIGINT/SIGTERM (docs/exit-codes.md).",
    )
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR|FILE.pt",
                   help="a run folder (its checkpoint.pt and config.yaml), a committed "
                        "run record (docs/results/runs/<grid>/<run>: its policy.pt and "
                        "config.yaml) or a checkpoint file with config.yaml beside it")
    p.add_argument("--episodes", type=int, default=100,
                   help="goals (= episodes) per precision (default 100)")
    p.add_argument("--epsilon", type=float, default=None,
                   help="the headline precision (default: the run's final precision e_m)")
    p.add_argument("--ladder", default=",".join(f"{e:g}" for e in DEFAULT_LADDER),
                   metavar="E1,E2,...",
                   help="more precisions to report, comma-separated; '' or none for only "
                        "--epsilon (default %(default)s)")
    p.add_argument("--arm-mode", choices=ARM_MODES, default=None,
                   help="simulator mode (default: the run's train.arm_mode)")
    p.add_argument("--position-noise-std", type=float, default=0.0, metavar="RAD",
                   help="Gaussian noise on the reported joint angles (default 0)")
    p.add_argument("--actuation-delay", type=float, default=0.0, metavar="S",
                   help="dynamic arm: dead time before each command moves (default 0)")
    p.add_argument("--aim-fraction", type=float, default=None, metavar="F",
                   help="ask the policy for F x epsilon and stop there, judged at epsilon "
                        "(0 < F <= 1; default: the run's task.aim_fraction)")
    p.add_argument("--seed", type=int, default=0,
                   help="goal seed (default 0); the run's seed gives the trainer's eval goals")
    p.add_argument("--json", metavar="OUT.json", help="also write the results as JSON")
    p.add_argument("--record-bag", metavar="DIR",
                   help="also record every episode as a rosbag2 MCAP folder DIR (new or "
                        "empty); play it back with: viewer --bag DIR")
    return p


def evaluate_policy(policy: Any, goals: list, arm: Any, epsilons: list[float],
                    recorder: Any = None) -> list[RungResult]:
    """Greedy episodes of ``policy`` (a TrainedPolicy) on ``goals`` at each epsilon; each
    episode also into ``recorder`` (a ``training.recording.EpisodeRecorder``) if given."""
    import numpy as np

    from pccl_agent.training.rollout import run_episode

    true_pose = getattr(arm, "true_tool_pose7", None)
    if recorder is not None:
        arm = recorder.wrap(arm)
    task = policy.task
    rungs = []
    for eps in epsilons:
        results = []
        for goal in goals:
            r = run_episode(task, policy.agent, arm, goal, task.aim(eps), explore=False,
                            rng=None, collect=False)
            if true_pose is not None:
                # With sensor noise the policy stops when it *believes* it is there (or runs
                # out of steps); success and errors are judged on where the tool really is.
                desired7 = np.concatenate([goal.position, goal.quat_xyzw])
                d_pos, d_orient = (float(d) for d in task.distances(true_pose(), desired7))
                r.final_pos_err, r.final_orient_err = d_pos, d_orient
            r.success = r.final_pos_err <= eps and r.final_orient_err <= eps
            if recorder is not None:
                recorder.write_all([goal], eps, [r], policy.task.config.max_steps)
            results.append(r)
        pos = [r.final_pos_err for r in results]
        orient = [r.final_orient_err for r in results]
        steps = [r.steps for r in results if r.success]
        rungs.append(RungResult(
            epsilon=eps, episodes=len(results), successes=len(steps),
            success_rate=len(steps) / len(results),
            mean_pos_err=statistics.fmean(pos), median_pos_err=statistics.median(pos),
            mean_orient_err=statistics.fmean(orient),
            median_orient_err=statistics.median(orient),
            mean_steps_to_success=statistics.fmean(steps) if steps else None))
    return rungs


def format_table(rungs: list[RungResult], headline: float) -> str:
    """A fixed-width table, one row per precision; the headline row is marked '*'."""
    header = (f" {'epsilon':>8}  {'success':>8}  {'pos err m (mean / median)':>25}  "
              f"{'orient err rad (mean / median)':>30}  {'steps':>6}")
    lines = [header, "-" * len(header)]
    for r in rungs:
        mark = "*" if math.isclose(r.epsilon, headline) else " "
        steps = "-" if r.mean_steps_to_success is None else f"{r.mean_steps_to_success:.1f}"
        pos = f"{r.mean_pos_err:.4f} / {r.median_pos_err:.4f}"
        orient = f"{r.mean_orient_err:.4f} / {r.median_orient_err:.4f}"
        lines.append(f"{mark}{r.epsilon:>8.4f}  {100 * r.success_rate:>7.1f}%  {pos:>25}  "
                     f"{orient:>30}  {steps:>6}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Evaluate, turning Ctrl-C or SIGTERM into one line and the shared interrupt code.

    Returns:
        The exit status (``pccl_msgs_py.exit_codes``).
    """
    try:
        with sigterm_as_interrupt():
            return _evaluate(argv)
    except KeyboardInterrupt:
        print("evaluate: interrupted; nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED


def _evaluate(argv: list[str] | None) -> int:
    """Parse, load, run the ladder and print it; the exit status."""
    args = build_parser().parse_args(argv)

    def fail(message: str) -> int:
        print(f"evaluate: {message}", file=sys.stderr)
        return EXIT_USAGE

    try:
        ladder = parse_epsilons(args.ladder)
        if args.epsilon is not None:
            check_epsilon(args.epsilon)
    except ValueError as exc:
        return fail(str(exc))
    if args.seed < 0:
        return fail(f"--seed must be >= 0, got {args.seed}")
    if args.episodes < 1:
        return fail(f"--episodes must be >= 1, got {args.episodes}")
    if not (math.isfinite(args.position_noise_std) and args.position_noise_std >= 0):
        return fail(f"--position-noise-std must be >= 0, got {args.position_noise_std}")
    if not (math.isfinite(args.actuation_delay) and 0 <= args.actuation_delay <= 1.0):
        return fail(f"--actuation-delay must be in [0, 1] s, got {args.actuation_delay}")
    if args.aim_fraction is not None and not 0 < args.aim_fraction <= 1:  # refuses NaN
        return fail(f"--aim-fraction must be in (0, 1], got {args.aim_fraction}")
    try:
        if args.record_bag is not None:
            check_new_bag(args.record_bag)
    except BagError as exc:
        return fail(str(exc))

    # Heavy imports (torch, pinocchio, mujoco) only after the arguments are known good.
    from pccl_agent.task.goals import GoalSampler
    from pccl_agent.training.policy import load_policy
    from pccl_agent.training.trainer import EVAL_SEED_OFFSET, seeds_for
    from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm
    from pccl_sim_bridge.kinematics import UR5eKinematics

    try:
        policy = load_policy(args.checkpoint)
    except CheckpointError as exc:
        return fail(f"cannot load the policy: {exc}")
    config = policy.config
    if args.aim_fraction is not None:
        config.task.aim_fraction = args.aim_fraction  # validated above; policy.task reads it
    headline = config.final_precision if args.epsilon is None else float(args.epsilon)
    epsilons = sorted({headline, *(e for e in ladder if not math.isclose(e, headline))})
    arm_mode = args.arm_mode or config.train.arm_mode

    kinematics = UR5eKinematics()
    sampler = GoalSampler(config.goals, kinematics, seed=args.seed + EVAL_SEED_OFFSET)
    goals = [sampler.sample() for _ in range(args.episodes)]
    sim_config = inprocess_sim_config(arm_mode, seeds_for(args.seed)["sim"],
                                      position_noise_std=args.position_noise_std,
                                      actuation_delay_s=args.actuation_delay)
    try:
        recorder = open_recorder(args.record_bag, sim_config.control_period)
    except BagError as exc:
        return fail(str(exc))
    arm = make_inprocess_arm(sim_config, kinematics)
    t0 = time.perf_counter()
    try:
        rungs = evaluate_policy(policy, goals, arm, epsilons, recorder)
    finally:
        arm.close()
        if recorder is not None:
            recorder.writer.close()
    wall_s = time.perf_counter() - t0

    print(f"checkpoint {policy.checkpoint_path} (epoch {policy.epoch}, e_m "
          f"{config.final_precision:g}, reward {config.task.reward}, encoding "
          f"{config.task.encoding})")
    print(f"{args.episodes} goals (seed {args.seed}), arm {arm_mode}, joint noise "
          f"{args.position_noise_std:g} rad, actuation delay {args.actuation_delay:g} s, "
          f"greedy policy aiming at {config.task.aim_fraction:g} x epsilon; "
          f"* = --epsilon (default e_m)")
    print(format_table(rungs, headline))
    if args.json:
        report = {
            "checkpoint": str(policy.checkpoint_path),
            "epoch": policy.epoch,
            "episodes": args.episodes,
            "seed": args.seed,
            "arm_mode": arm_mode,
            "position_noise_std": args.position_noise_std,
            "actuation_delay_s": args.actuation_delay,
            "aim_fraction": config.task.aim_fraction,
            "final_precision": config.final_precision,
            "epsilon": headline,
            "reward": config.task.reward,
            "encoding": config.task.encoding,
            "wall_s": round(wall_s, 3),
            "results": [asdict(r) for r in rungs],
        }
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {out}")
    if recorder is not None:
        print(f"recorded {recorder.episodes} episodes, {recorder.writer.finish()}")
    return EXIT_OK


def open_recorder(path: str | None, step_s: float) -> Any:
    """An ``EpisodeRecorder`` into a new bag at ``path``, or None without one; BagError
    (a sentence naming the path) when it cannot be created."""
    if path is None:
        return None
    from pccl_agent.training.recording import EpisodeRecorder
    from pccl_msgs_py.bags import BagWriter

    return EpisodeRecorder(BagWriter(path), step_s)


if __name__ == "__main__":
    sys.exit(main())
