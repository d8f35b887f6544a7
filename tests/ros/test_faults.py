"""Faults survived: nodes killed mid-training come back and the run goes on."""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pccl_agent.training.checkpoint import load_checkpoint
from pccl_msgs_py import contract

SIM = ("pccl_sim_bridge.sim_node", "--ros-args", "-p", "mode:=kinematic",
       "-p", "idle_publish_hz:=0.0")
CURRICULUM = ("pccl_curriculum.curriculum_node", "--ros-args", "-p", "e0:=0.4", "-p", "em:=0.2",
              "-p", "decay_epochs:=4")


def epochs_done(run_dir: Path) -> list[int]:
    path = run_dir / "metrics.csv"
    if not path.exists():
        return []
    with path.open() as fh:
        return [int(r["epoch"]) for r in csv.DictReader(fh)]


def wait_for_epochs(run_dir: Path, n: int, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while len(epochs_done(run_dir)) < n:
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() < deadline, f"no {n} epochs within {timeout_s} s"
        time.sleep(0.2)


def start_train(run_dir: Path, epochs: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pccl_agent.apps.train", "--preset", "paper", "--attach",
         "--epochs", str(epochs),
         "--e0", "0.4", "--em", "0.2", "--decay-epochs", "4", "--episodes-per-epoch", "3",
         "--eval-every", "100", "--eval-goals", "2", "--buffer-size", "20000", "--no-progress",
         "--run-dir", str(run_dir), "--set", "train.arm_timeout_s=2.0",
         "--set", "train.curriculum_timeout_s=2.0", "--set", "train.arm_recovery_timeout_s=60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.ros
@pytest.mark.slow
def test_arm_killed_mid_training_is_waited_for_and_training_continues(
        ros_domain: int, tmp_path: Path, node_processes) -> None:
    sim = node_processes.start(*SIM)
    node_processes.start(*CURRICULUM)
    run_dir = tmp_path / "run"
    train = start_train(run_dir, epochs=6)
    node_processes.procs.append(train)
    wait_for_epochs(run_dir, 2, train, timeout_s=60)
    os.kill(sim.pid, signal.SIGKILL)  # no goodbye on the graph: the agent must notice
    sim.wait(timeout=5)
    time.sleep(3.0)
    node_processes.start(*SIM)
    _, err = train.communicate(timeout=120)
    assert train.returncode == 0, err[-3000:]
    # The interface that went silent is named: the kill lands either mid-step (a topic) or,
    # less often, while the agent waits on a reset (the service).
    silent_interfaces = (contract.EE_POSE_TOPIC, contract.JOINT_STATES_TOPIC,
                         contract.RESET_SERVICE)
    assert any(name in err for name in silent_interfaces), err[-3000:]
    assert "episode dropped" in err
    assert epochs_done(run_dir) == list(range(6))  # no epoch missing or duplicated
    assert load_checkpoint(run_dir / "checkpoint.pt")["epoch"] == 6


@pytest.mark.ros
@pytest.mark.slow
def test_curriculum_restart_republishes_and_no_epoch_uses_a_stale_epsilon(
        ros_domain: int, tmp_path: Path, node_processes) -> None:
    node_processes.start(*SIM)
    curriculum = node_processes.start(*CURRICULUM)
    run_dir = tmp_path / "run"
    train = start_train(run_dir, epochs=6)
    node_processes.procs.append(train)
    wait_for_epochs(run_dir, 2, train, timeout_s=60)
    os.kill(curriculum.pid, signal.SIGKILL)
    curriculum.wait(timeout=5)
    time.sleep(3.0)
    node_processes.start(*CURRICULUM)
    _, err = train.communicate(timeout=120)
    assert train.returncode == 0, err[-3000:]
    with (run_dir / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    expected = {0: 0.4, 4: 0.2, 5: 0.2}  # eps(0) = e0, eps(k >= s) = em
    for row in rows:
        epoch = int(row["epoch"])
        if epoch in expected:
            assert float(row["epsilon"]) == pytest.approx(expected[epoch], abs=1e-12)
    eps = [float(r["epsilon"]) for r in rows]
    assert eps == sorted(eps, reverse=True) and len(set(eps)) >= 4  # fresh value each epoch


def test_trainer_sigkilled_mid_epoch_resumes_from_the_last_complete_checkpoint(
        tmp_path: Path) -> None:
    run_dir = tmp_path / "killed"
    args = [sys.executable, "-m", "pccl_agent.apps.train", "--preset", "paper",
            "--transport", "inproc", "--epochs", "40",
            "--episodes-per-epoch", "3", "--eval-every", "100", "--eval-goals", "2",
            "--buffer-size", "20000", "--no-progress", "--run-dir", str(run_dir),
            "--set", "train.checkpoint_every=2", "--set", "ddpg.hidden=[64,64]"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_epochs(run_dir, 5, proc, timeout_s=60)
        os.kill(proc.pid, signal.SIGKILL)  # no cleanup, maybe in the middle of a write
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    saved = load_checkpoint(run_dir / "checkpoint.pt")["epoch"]  # never half written
    assert saved % 2 == 0 and saved >= 4
    again = subprocess.run([sys.executable, "-m", "pccl_agent.apps.train",
                            "--resume", str(run_dir),
                            "--epochs", str(saved + 3), "--no-progress"],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr[-2000:]
    assert epochs_done(run_dir) == list(range(saved + 3))  # no duplicated or missing epoch


@pytest.mark.ros
@pytest.mark.slow
def test_sigterm_stops_training_and_the_nodes_it_started(ros_domain: int,
                                                         tmp_path: Path) -> None:
    """`kill <train>` must not leave its sim and curriculum nodes answering on the domain."""
    run_dir = tmp_path / "run"
    train = subprocess.Popen(
        [sys.executable, "-m", "pccl_agent.apps.train", "--preset", "paper", "--epochs", "200",
         "--e0", "0.4", "--em", "0.2", "--decay-epochs", "4", "--episodes-per-epoch", "2",
         "--eval-every", "1000",
         "--buffer-size", "20000", "--no-progress", "--run-dir", str(run_dir),
         "--set", "train.checkpoint_every=1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_epochs(run_dir, 2, train, timeout_s=90)
        train.send_signal(signal.SIGTERM)
        _, err = train.communicate(timeout=60)
    finally:
        if train.poll() is None:
            train.kill()
            train.communicate()
    assert train.returncode == 130, err[-3000:]
    assert f"--resume {run_dir}" in err
    pids = [int(pid) for pid in re.findall(r"started \w+ \(pid (\d+)\)", err)]
    assert len(pids) == 2, err[-3000:]  # sim_node and curriculum_node
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert load_checkpoint(run_dir / "checkpoint.pt")["epoch"] >= 1  # resumable


def test_started_processes_can_be_interrupted_however_the_suite_was_launched() -> None:
    """The SIGINT tests measure nothing when SIGINT is ignored (conftest restores it)."""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    child = subprocess.run(
        [sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT))"],
        capture_output=True, text=True, timeout=30, check=True)
    assert "default_int_handler" in child.stdout


def test_an_interrupt_during_a_checkpoint_write_waits_for_the_write(tmp_path: Path) -> None:
    from pccl_agent.training.checkpoint import interrupts_deferred, save_checkpoint

    written = False
    with pytest.raises(KeyboardInterrupt), interrupts_deferred():
        os.kill(os.getpid(), signal.SIGINT)  # held until the block ends
        save_checkpoint(tmp_path / "c.pt", {"epoch": 7})
        written = True
    assert written and load_checkpoint(tmp_path / "c.pt")["epoch"] == 7
