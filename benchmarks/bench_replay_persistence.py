"""Cost of persisting the replay buffer with each checkpoint (train.persist_replay).

Fills a buffer with the trainer's transition layout and times an atomic save
(tmp + fsync + rename, as checkpoints are written) and a weights-only load.
Usage: .venv/bin/python benchmarks/bench_replay_persistence.py --transitions 100000 1000000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pccl_agent.replay.buffer import ReplayBuffer
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.checkpoint import load_checkpoint, save_checkpoint
from pccl_agent.training.rollout import replay_fields


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, nargs="+", default=[100_000, 1_000_000])
    args = parser.parse_args()
    task = ReachTask()
    fields = {**replay_fields(task), "t": (), "T": ()}
    rng = np.random.default_rng(0)
    print("| transitions | file MB | save s | load s |\n|---:|---:|---:|---:|")
    for n in args.transitions:
        buffer = ReplayBuffer(n, fields, seed=0)
        chunk = 10_000
        for start in range(0, n, chunk):
            m = min(chunk, n - start)
            buffer.add_batch(**{k: rng.standard_normal((m, *shape)) for k, shape in
                                fields.items()})
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "replay.pt"
            t0 = time.perf_counter()
            save_checkpoint(path, buffer.state_dict())
            save_s = time.perf_counter() - t0
            size = path.stat().st_size / 1e6
            t0 = time.perf_counter()
            load_checkpoint(path)
            load_s = time.perf_counter() - t0
        print(f"| {n:,} | {size:,.0f} | {save_s:.2f} | {load_s:.2f} |")


if __name__ == "__main__":
    main()
