"""A seeded 20-epoch in-process run, pinned: its metrics.csv is bit-identical to the one
recorded in tests/data, wall time aside.

A refactor that moves code must not change what training computes; when a change is meant
to change it, regenerate the pins with the command in ``PINNED_ARGS`` and say why in the
commit. The pins were made on this project's 2-core x86_64 CI machines (torch 2.13.0 CPU,
one thread); another CPU family may round differently.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"
PINNED_ARGS = ("--transport", "inproc", "--epochs", "20", "--seed", "3", "--eval-every", "10",
               "--eval-goals", "20", "--buffer-size", "100000", "--no-progress")
"""``python -m pccl_agent.apps.train --preset NAME --run-dir DIR`` plus these."""
UNPINNED = ("wall_s",)


def metrics_without_wall_time(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return [{k: v for k, v in row.items() if k not in UNPINNED}
                for row in csv.DictReader(fh)]


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["paper", "precise"])
def test_a_seeded_run_matches_its_pin(preset: str, tmp_path: Path) -> None:
    run_dir = tmp_path / preset
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.run([sys.executable, "-m", "pccl_agent.apps.train", "--preset", preset,
                           "--run-dir", str(run_dir), *PINNED_ARGS],
                          capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = metrics_without_wall_time(run_dir / "metrics.csv")
    pinned = metrics_without_wall_time(DATA / f"pinned_metrics_{preset}_seed3.csv")
    assert len(got) == len(pinned) == 20
    for epoch, (row, pin) in enumerate(zip(got, pinned, strict=True)):
        assert row == pin, f"epoch {epoch} differs from the pin"
