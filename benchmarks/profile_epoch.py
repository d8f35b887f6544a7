"""Profile: where a training run's wall time goes, by phase, for any ablation row.

Runs ``train --transport inproc`` of the row (its own --set items) for ``--epochs`` epochs
under cProfile, in this process, into a temporary run folder, with an evaluation and a
checkpoint every ``--every`` epochs, then prints one markdown table: seconds per epoch and
share of the run for rollouts (split into the policy's forward passes, the arm steps, the
observations and the rest), replay writes, updates (split into replay sampling with its
observation rebuild, and the gradient steps), evaluations, checkpoints, and the rest
(metrics, TensorBoard, start-up). cProfile adds its own overhead to every Python call, so
the shares are the figures to read; ``bench_train.py`` gives unprofiled rates.

    .venv/bin/python benchmarks/profile_epoch.py                    # the fast coupled row
    .venv/bin/python benchmarks/profile_epoch.py --row precise-gain-0.25+log-reward+planar-wrist
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

import torch

from pccl_agent.apps.train import main as train_main
from pccl_agent.research.grids import RunSpec
from pccl_agent.research.recipes import ABLATIONS

DEFAULT_ROW = ("precise-gain-0.25+log-reward+planar-wrist+arms-10+hidden-256x256+batch-256x32"
               "+jacobian-step")

PHASES: tuple[tuple[str, str, str, tuple[str, ...] | None], ...] = (
    # (label, file suffix, function, only when called from these functions, or None)
    ("rollouts", "training/trainer.py", "_training_episodes", None),
    ("  policy forward passes (also in evaluations)", "algos/ddpg.py", "act", None),
    ("  arm steps, batched (also in evaluations)", "pccl_sim_bridge/arm_batch.py", "step",
     None),
    ("  arm steps, one arm (also in evaluations)", "pccl_sim_bridge/inproc_arm.py", "step",
     None),
    ("  observations (also in evaluations)", "task/reach.py", "observation",
     ("run_episodes", "reach_steps")),
    ("replay writes", "replay/buffer.py", "add_batch", None),
    ("updates", "algos/ddpg.py", "train", None),
    ("  replay sampling + observations", "training/trainer.py", "_sample", None),
    ("  gradient steps", "algos/ddpg.py", "_update", None),
    ("evaluations", "training/trainer.py", "evaluate", None),
    ("checkpoints", "training/trainer.py", "save", None),
)


def cumulative(stats: pstats.Stats, suffix: str, name: str,
               callers_of_interest: tuple[str, ...] | None) -> float:
    """Cumulative seconds of the function ``name`` in a file ending ``suffix`` (summed over
    matches), counting only calls from ``callers_of_interest`` when given."""
    total = 0.0
    for (path, _line, func), (_cc, _nc, _tt, ct, callers) in stats.stats.items():
        if func != name or not path.endswith(suffix):
            continue
        if callers_of_interest is None:
            total += ct
        else:
            total += sum(c[3] for (_p, _l, f), c in callers.items()
                         if f in callers_of_interest)
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--row", default=DEFAULT_ROW, help="ablation row (experiments --list)")
    p.add_argument("--epochs", type=int, default=100, help="epochs profiled (default 100)")
    p.add_argument("--every", type=int, default=50,
                   help="evaluation and checkpoint period in epochs (default 50)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    if args.row not in ABLATIONS:
        p.error(f"unknown row '{args.row}'; see experiments --list")
    torch.set_num_threads(1)
    reward, curriculum, sets = ABLATIONS[args.row]
    spec = RunSpec(args.row, reward, curriculum, args.seed, args.epochs, args.every, sets)
    with tempfile.TemporaryDirectory() as tmp:
        train_args = [*spec.train_args(Path(tmp) / "run"), "--set",
                      f"train.checkpoint_every={args.every}", "--set",
                      "train.persist_replay=false", "--set", "train.tensorboard=true"]
        profiler = cProfile.Profile()
        t0 = time.perf_counter()
        profiler.enable()
        code = train_main(train_args)
        profiler.disable()
        wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"train exited {code}")
    stats = pstats.Stats(profiler)
    print(f"{args.row}, seed {args.seed}: {args.epochs} epochs profiled, {wall:.1f} s "
          f"({time.strftime('%Y-%m-%d %H:%M')})")
    print("| phase | s per epoch | share of the run |")
    print("|---|---:|---:|")
    top = 0.0
    for label, suffix, name, caller in PHASES:
        seconds = cumulative(stats, suffix, name, caller)
        if not label.startswith(" "):
            top += seconds
        if seconds > 0:
            print(f"| {label} | {seconds / args.epochs:.3f} | {seconds / wall:.0%} |")
    print(f"| the rest (metrics, TensorBoard, start-up) | {(wall - top) / args.epochs:.3f} | "
          f"{(wall - top) / wall:.0%} |")
    print(f"| **all** | {wall / args.epochs:.3f} | 100% |")


if __name__ == "__main__":
    main()
