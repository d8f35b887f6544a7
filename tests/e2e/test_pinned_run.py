"""A seeded 20-epoch in-process run, pinned: its metrics.csv is bit-identical to the one
recorded in tests/data, wall time aside.

A refactor that moves code must not change what training computes; when a change is meant
to change it, regenerate the pins with the command in ``PINNED_ARGS`` and say why in the
commit.

float32 kernels round differently on different CPUs (measured: an AVX-512 AMD EPYC and the
machine the first pins were made on agree to 7e-8 in epoch 0's critic loss, and the gap grows
chaotically to 1e-1 by epoch 17). So each pin is for one CPU, named by ``cpu_key()``: on a CPU
with a pin the run must match it bit for bit; on any other, epochs 0-1 must match the first
pin to float32 rounding (1e-5 relative) and its rollout counts exactly, which still catches a
change of what is computed. ``PCCL_WRITE_PIN=1`` writes this CPU's pin.
"""

from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"
PINNED_ARGS = ("--transport", "inproc", "--epochs", "20", "--seed", "3", "--eval-every", "10",
               "--eval-goals", "20", "--buffer-size", "100000", "--no-progress")
"""``python -m pccl_agent.apps.train --preset NAME --run-dir DIR`` plus these."""
UNPINNED = ("wall_s",)
EXACT = ("epoch", "epsilon", "env_steps", "episodes")
"""Columns no CPU's rounding can change in the first epochs."""


def cpu_key() -> str:
    """This machine's CPU model, family and the ISA torch dispatches to, as a file-name slug
    (``training.machine``: the family because a VM's model name can be just "AMD EPYC", and
    an AVX-512 EPYC of family 25 and one of family 26 round this run differently from
    epoch 0 on)."""
    from pccl_agent.training.machine import cpu_family, cpu_model, vector_isa

    slug = re.sub(r"[^a-z0-9]+", "-",
                  f"{cpu_model()} family {cpu_family()} {vector_isa()}".lower())
    return slug.strip("-")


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
    assert len(got) == 20
    own = DATA / f"pinned_metrics_{preset}_seed3.{cpu_key()}.csv"
    if os.environ.get("PCCL_WRITE_PIN") == "1":
        with own.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(got[0]))
            writer.writeheader()
            writer.writerows(got)
    if own.exists():
        for epoch, (row, pin) in enumerate(zip(got, metrics_without_wall_time(own),
                                               strict=True)):
            assert row == pin, f"epoch {epoch} differs from {own.name}"
        return
    first = metrics_without_wall_time(DATA / f"pinned_metrics_{preset}_seed3.csv")
    for epoch in (0, 1):
        for column, pinned in first[epoch].items():
            if column in EXACT or pinned == "":
                assert got[epoch][column] == pinned, f"epoch {epoch} {column}"
            else:
                assert math.isclose(float(got[epoch][column]), float(pinned), rel_tol=1e-5), (
                    f"epoch {epoch} {column}: {got[epoch][column]} vs {pinned}")
