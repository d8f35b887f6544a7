"""``sb3_peer``: Stable-Baselines3 SAC + HER on the project's gymnasium env, as a peer.

What a roboticist gets by gluing an off-the-shelf learner to the same task instead of this
stack's trainer: SB3's SAC with its hindsight replay buffer (``future``, 4 relabelled goals
per transition, sparse reward) on ``PcclReach-v0`` built from an ablation row's config (its
goals, arm mode and horizon), with the row's own PCCL schedule tightening the env's epsilon
as training goes (the env step count mapped onto the row's epochs), for ``--steps`` env
steps. The trained policy is then judged exactly as a grid run's final evaluations are: the
same evaluation goals and simulator seeds (``dls_baseline.evaluate_on_row_goals``), the
kinematic arm and the stand-in, the precision ladder.

    python -m pccl_agent.research.sb3_peer --seed 0 --steps 230000 --json OUT.json

The env gives SB3 the paper's observation (tool pose and joints, goal) and fixed-scale
steps: the row's extra inputs (goal error, Jacobian or IK step) and its fine-motion step
scale depend on the desired goal, which SB3's HER buffer swaps without recomputing them.
Needs ``stable-baselines3`` (requirements-dev.txt).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from pccl_agent.research.dls_baseline import evaluate_on_row_goals, row_config
from pccl_agent.research.recipes import ANY_POSE_ROW
from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, sigterm_as_interrupt

DEFAULT_STEPS = 230_000
"""Env steps of training: at least what the any-pose recipe's runs use (~220k in 600
epochs)."""
DEFAULT_TRAIN_FREQ = 20
"""Env steps per SB3 gradient step (of 256): the any-pose recipe's own ratio (32 updates of
256 an epoch of ~620 env steps, 9,600 in a run), so both learners get the same updates.
SB3's default (1) costs ~20 times the compute: ~40 steps/s here."""


class SB3Agent:
    """A trained SB3 model behind the project's ``agent.act(obs)``: the UVFA input is split
    back into the env's dict observation."""

    def __init__(self, model: Any, task: Any) -> None:
        self.model = model
        self.task = task

    def act(self, obs: np.ndarray, explore: bool = False,
            rng: np.random.Generator | None = None) -> np.ndarray:
        state, goal = self.task.state_and_goal(obs)
        action, _ = self.model.predict({"observation": state,
                                        "achieved_goal": state[:self.task.goal_dim],
                                        "desired_goal": goal}, deterministic=True)
        return np.asarray(action, dtype=np.float64)


class SB3Policy:
    """What ``evaluate_policy`` runs: the env's task and the SB3 agent."""

    def __init__(self, model: Any, task: Any) -> None:
        self.task = task
        self.agent = SB3Agent(model, task)


def train_peer(row: str, seed: int, steps: int, train_freq: int = DEFAULT_TRAIN_FREQ,
               learning_starts: int = 1000) -> tuple[Any, Any]:
    """SB3 SAC + HER trained ``steps`` env steps on row ``row``'s env, one gradient step
    every ``train_freq`` env steps; (model, env)."""
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    from pccl_agent.envs.gym_env import PcclReachEnv
    from pccl_curriculum.schedules import epsilon_at

    torch.set_num_threads(1)
    config = row_config(row, seed)
    schedule, epochs = config.curriculum, config.train.epochs
    config.task.reward = "sparse"  # HER's usual setting: success or not
    env = PcclReachEnv.from_config(config, epsilon=epsilon_at(schedule, 0))
    env.reset(seed=seed)

    class Curriculum(BaseCallback):
        """The row's epsilon for the epoch this many env steps correspond to."""

        def _on_step(self) -> bool:
            epoch = min(epochs - 1, self.num_timesteps * epochs // steps)
            env.epsilon = float(epsilon_at(schedule, epoch))
            return True

    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
                learning_starts=learning_starts, policy_kwargs={"net_arch": [256, 256]},
                train_freq=train_freq, gradient_steps=1, batch_size=256,
                seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps, callback=Curriculum())
    env.epsilon = float(config.final_precision)
    return model, env


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sb3_peer", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--row", default=ANY_POSE_ROW, help=f"ablation row (default {ANY_POSE_ROW})")
    p.add_argument("--seed", type=int, default=0, help="training and evaluation seed")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS,
                   help=f"env steps of training (default {DEFAULT_STEPS})")
    p.add_argument("--train-freq", type=int, default=DEFAULT_TRAIN_FREQ,
                   help=f"env steps per gradient step (default {DEFAULT_TRAIN_FREQ}: the "
                        "recipe's own update-to-data ratio; SB3's default is 1)")
    p.add_argument("--episodes", type=int, default=100, help="evaluation goals (default 100)")
    p.add_argument("--json", metavar="OUT.json", help="also write the results")
    return p


def main(argv: list[str] | None = None) -> int:
    from pccl_agent.apps.evaluate import DEFAULT_LADDER

    args = build_parser().parse_args(argv)
    try:
        if args.steps < 2 or args.episodes < 1 or args.seed < 0 or args.train_freq < 1:
            raise ValueError("--steps must be >= 2, --episodes, --train-freq >= 1 and "
                             "--seed >= 0")
        config = row_config(args.row, args.seed)
    except ValueError as exc:
        print(f"sb3_peer: {exc}", file=sys.stderr)
        return EXIT_USAGE
    ladder = list(DEFAULT_LADDER)
    try:
        with sigterm_as_interrupt():
            start = time.perf_counter()
            model, env = train_peer(args.row, args.seed, args.steps, args.train_freq,
                                    learning_starts=min(1000, args.steps // 2))
            wall_s = time.perf_counter() - start
            results = evaluate_on_row_goals(SB3Policy(model, env.task), config, args.seed,
                                            args.episodes, ladder)
    except KeyboardInterrupt:
        print("sb3_peer: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    for arm, rungs in results.items():
        print(f"{arm}: " + ", ".join(f"{r['epsilon']:g}: {r['success_rate']:.2f}"
                                     for r in rungs))
    print(f"{args.steps} env steps, {wall_s:.0f} s of training")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"row": args.row, "seed": args.seed, "steps": args.steps, "wall_s": wall_s,
             "train_freq": args.train_freq,
             "learner": "stable-baselines3 SAC + HerReplayBuffer (future, k=4), sparse",
             "ladder": ladder, "results": results}, indent=2))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
