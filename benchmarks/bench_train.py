"""Benchmark: training end to end, in env steps per second, beside the simulator's ceiling.

For each arm mode (kinematic, dynamic) and arm count N (1 and the default preset's 10), a
trainer of ``--preset`` (default: the default preset, any-pose) runs ``--epochs`` epochs
in process (after one warm-up epoch) and the table gives: env steps/s of the whole epoch
(rollouts + replay + updates), where the epoch's time goes (rollouts with their replay
writes, updates), one 100-goal evaluation, and the ratio of the end-to-end rate to the
bare simulator's (``UR5eSim.step`` with no FK, no policy, no learner: the ceiling). Rows
run in interleaved rounds so a noisy neighbour hits all alike; each figure is the median
round.

    .venv/bin/python benchmarks/bench_train.py
    .venv/bin/python benchmarks/bench_train.py --preset precise --hidden 512,256,64
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from pccl_agent.config import (
    DEFAULT_PRESET,
    PRESETS,
    ExperimentConfig,
    apply_overrides,
    preset_overrides,
)
from pccl_agent.training.trainer import ScheduleEpsilon, Trainer
from pccl_agent.transports.inprocess import make_inprocess_arm, make_inprocess_arm_batch
from pccl_sim_bridge.simulator import SimConfig, UR5eSim


def make_trainer(preset: str, mode: str, arms: int, hidden: tuple[int, ...] | None,
                 run_dir: Path) -> Trainer:
    config = ExperimentConfig()
    apply_overrides(config, preset_overrides(preset))
    apply_overrides(config, {"train": {"transport": "inproc", "arm_mode": mode,
                                       "num_arms": arms, "buffer_size": 200_000,
                                       "persist_replay": False}})
    if hidden is not None:
        apply_overrides(config, {"ddpg": {"hidden": list(hidden)}})
    config.validate()
    sim = SimConfig(mode=mode, seed=0)
    batch = make_inprocess_arm_batch(sim, arms) if arms > 1 else None
    return Trainer(config, make_inprocess_arm(sim), ScheduleEpsilon(config.curriculum),
                   run_dir, arm_batch=batch)


def time_epochs(trainer: Trainer, epochs: int, first: int) -> dict[str, float]:
    """Wall time of ``epochs`` epochs, split into updates and the rest (rollouts)."""
    spent = {"updates": 0.0}
    train = trainer.agent.train

    def timed_train(*args, **kwargs):
        t = time.perf_counter()
        out = train(*args, **kwargs)
        spent["updates"] += time.perf_counter() - t
        return out

    trainer.agent.train = timed_train
    trainer.config.train.eval_every = 10**9  # evaluation is timed on its own below
    steps = trainer.env_steps
    t0 = time.perf_counter()
    for epoch in range(first, first + epochs):
        trainer.train_epoch(epoch)
    total = time.perf_counter() - t0
    trainer.agent.train = train
    t1 = time.perf_counter()
    trainer.evaluate()
    return {"steps": trainer.env_steps - steps, "total": total, "updates": spent["updates"],
            "eval": time.perf_counter() - t1}


def bare_ceiling(mode: str, steps: int) -> float:
    """Steps/s of ``UR5eSim.step`` alone, uniform increments, a reset every 100 steps."""
    sim = UR5eSim(SimConfig(mode=mode, seed=0))
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 6)) * np.pi / 6  # as bench_sim.py
    sim.reset()
    t = time.perf_counter()
    for i, a in enumerate(actions):
        if i % 100 == 0:
            sim.reset()
        sim.step(a)
    return steps / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--epochs", type=int, default=4, help="timed epochs per row and round")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (median)")
    p.add_argument("--arms", default="1,10", help="arm counts N to compare")
    p.add_argument("--modes", default="kinematic,dynamic")
    p.add_argument("--preset", choices=sorted(PRESETS), default=DEFAULT_PRESET,
                   help="the recipe trained (default %(default)s)")
    p.add_argument("--hidden", default=None,
                   help="actor/critic hidden sizes, e.g. 256,256 (default: the preset's)")
    args = p.parse_args()
    hidden = None if args.hidden is None else tuple(int(h) for h in args.hidden.split(","))
    rows = [(mode, int(n)) for mode in args.modes.split(",") for n in args.arms.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        trainers = {row: make_trainer(args.preset, *row, hidden,
                                      Path(tmp) / f"{row[0]}-{row[1]}")
                    for row in rows}
        for trainer in trainers.values():
            trainer.train_epoch(0)  # warm-up: first allocations, first forward passes
        results: dict[tuple[str, int], list[dict[str, float]]] = {row: [] for row in rows}
        for r in range(args.rounds):
            for row, trainer in trainers.items():
                results[row].append(time_epochs(trainer, args.epochs, 1 + r * args.epochs))
    ceilings = {mode: bare_ceiling(mode, 20_000 if mode == "kinematic" else 2_000)
                for mode in {m for m, _ in rows}}
    nets = next(iter(trainers.values())).config.ddpg.hidden
    print(f"--preset {args.preset}, hidden {tuple(nets)}, {args.epochs} epochs x "
          f"{args.rounds} rounds (median round)")
    print("| arm | N | env steps/s | s/epoch | rollouts s/epoch | updates s/epoch | "
          "100-goal eval s | bare sim steps/s | ratio |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for (mode, n), runs in results.items():
        med = {k: statistics.median(run[k] for run in runs) for k in runs[0]}
        rate = med["steps"] / med["total"]
        per = med["total"] / args.epochs
        upd = med["updates"] / args.epochs
        print(f"| {mode} | {n} | {rate:,.0f} | {per:.3f} | {per - upd:.3f} | {upd:.3f} | "
              f"{med['eval']:.2f} | {ceilings[mode]:,.0f} | {rate / ceilings[mode]:.3f} |")


if __name__ == "__main__":
    main()
