"""SIGKILL at any moment loses at most the work since the last checkpoint: a small
in-process run killed at random points (mid-epoch, mid-evaluation, mid-write) and resumed
each time ends exactly as the same run unbroken, and its summary lists every resume with
its replay restored."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from pccl_agent.training.checkpoint import load_checkpoint

EPOCHS = 24
RUN = ["--preset", "paper", "--transport", "inproc", "--epochs", str(EPOCHS),
       "--episodes-per-epoch", "2", "--eval-every", "5", "--eval-goals", "2",
       "--buffer-size", "20000", "--no-progress", "--seed", "11",
       "--set", "train.checkpoint_every=1", "--set", "ddpg.hidden=[32,32]",
       "--set", "ddpg.updates_per_epoch=8", "--set", "train.tensorboard=false"]
KILLS = 3


def train_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "pccl_agent.apps.train", *args]


def rows(run_dir: Path) -> list[dict[str, str]]:
    path = run_dir / "metrics.csv"
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def without_wall_time(run_dir: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows(run_dir)]


def kill_at_a_random_point(cmd: list[str], run_dir: Path, rng: random.Random) -> bool:
    """Start ``cmd``; once it has run two epochs more than the folder held, SIGKILL it
    after a random delay of up to 1.5 epochs (as long as the second of them took, so the
    kill lands mid-epoch, mid-evaluation or mid-write on a fast machine or a slow one).
    False if it finished first."""
    start_rows = len(rows(run_dir))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        first_new_row = None
        while len(rows(run_dir)) < start_rows + 2 and proc.poll() is None:
            assert time.monotonic() < deadline, "no progress within 60 s"
            if first_new_row is None and len(rows(run_dir)) > start_rows:
                first_new_row = time.monotonic()
            time.sleep(0.005)
        epoch_s = time.monotonic() - (first_new_row or time.monotonic())
        time.sleep(rng.uniform(0.0, 1.5 * max(epoch_s, 0.01)))
        if proc.poll() is not None:
            assert proc.returncode == 0, proc.stderr.read()[-2000:] if proc.stderr else ""
            return False
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        return True
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.slow
def test_a_run_killed_at_random_points_ends_as_the_unbroken_run(tmp_path: Path) -> None:
    seed = int(os.environ.get("PCCL_KILL_SEED", time.time_ns() % 10_000))
    rng = random.Random(seed)
    unbroken = tmp_path / "unbroken"
    done = subprocess.run(train_cmd(*RUN, "--run-dir", str(unbroken)), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]

    killed = tmp_path / "killed"
    kills = resumed = 0
    cmd = train_cmd(*RUN, "--run-dir", str(killed))
    while kills < KILLS and kill_at_a_random_point(cmd, killed, rng):
        kills += 1
        cmd = train_cmd("--resume", str(killed), "--no-progress")
        if load_checkpoint(killed / "checkpoint.pt")["epoch"] >= EPOCHS:
            break  # killed after its last checkpoint: a resume finds it finished
        resumed += 1
    finished_when_killed = resumed < kills
    assert kills == KILLS or finished_when_killed, (
        f"the run finished before {KILLS} kills (PCCL_KILL_SEED={seed})")
    last = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert last.returncode == 0, f"PCCL_KILL_SEED={seed}: {last.stderr[-2000:]}"

    # nothing lost: every epoch once, the same numbers and the same final weights
    assert without_wall_time(killed) == without_wall_time(unbroken), f"PCCL_KILL_SEED={seed}"
    a = load_checkpoint(killed / "checkpoint.pt")["agent"]
    b = load_checkpoint(unbroken / "checkpoint.pt")["agent"]
    assert all(torch.equal(a[n][k], b[n][k]) for n in ("actor", "critic") for k in a[n])

    # one resume per kill, each with the replay it had, at epochs that only grow
    resumes = json.loads((killed / "summary.json").read_text())["resumes"]
    assert len(resumes) == resumed, f"PCCL_KILL_SEED={seed}: {resumes}"
    steps = {int(r["epoch"]) + 1: int(r["env_steps"]) for r in rows(unbroken)}
    for entry in resumes:
        assert entry["replay_restored"] is True
        assert entry["transitions_restored"] == entry["env_steps"] == steps[entry["epoch"]]
    assert [r["epoch"] for r in resumes] == sorted({r["epoch"] for r in resumes})
    assert not list((killed / "replay").glob("*.tmp"))

    # and a resume of the finished run says so, changes nothing, and exits 0
    before = (killed / "checkpoint.pt").read_bytes()
    again = subprocess.run(train_cmd("--resume", str(killed)), capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 0
    assert again.stdout.strip().splitlines() == [
        f"train: {killed} already finished: {EPOCHS} of {EPOCHS} epochs done; nothing to "
        f"do (more epochs: --resume {killed} --epochs N)"]
    assert (killed / "checkpoint.pt").read_bytes() == before
