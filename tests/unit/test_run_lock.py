"""One train process per run folder (``pccl_agent.training.run_lock``)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pccl_agent.training.run_lock import LOCK_NAME, RunFolderBusyError, RunFolderLock

HOLD_LOCK = textwrap.dedent("""
    import sys, time
    from pccl_agent.training.run_lock import RunFolderLock
    with RunFolderLock(sys.argv[1]):
        print("held", flush=True)
        time.sleep(60)
""")


def hold_in_child(run_dir: Path) -> subprocess.Popen:
    child = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(run_dir)],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"  # bounded: the child exits in 60 s
    return child


def test_a_second_holder_is_refused_naming_the_first(tmp_path: Path) -> None:
    with RunFolderLock(tmp_path):
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(RunFolderBusyError, match=f"pid {os.getpid()}"):
            RunFolderLock(tmp_path).__enter__()
    with RunFolderLock(tmp_path):  # released on exit: free again
        pass


def test_a_killed_holder_leaves_no_stale_lock(tmp_path: Path) -> None:
    child = hold_in_child(tmp_path)
    try:
        with pytest.raises(RunFolderBusyError, match=f"pid {child.pid}"):
            RunFolderLock(tmp_path).__enter__()
    finally:
        child.kill()
        child.wait(10)
    with RunFolderLock(tmp_path):  # SIGKILL released it
        pass


def test_train_refuses_a_run_folder_in_use_and_touches_nothing(tmp_path: Path) -> None:
    import yaml

    from pccl_agent.config import ExperimentConfig

    run_dir = tmp_path / "busy"
    run_dir.mkdir()
    theirs = ExperimentConfig()
    theirs.train.run_dir = str(run_dir)
    their_config = yaml.safe_dump(theirs.to_dict(), sort_keys=False)
    (run_dir / "config.yaml").write_text(their_config)  # a valid one: --resume reads it
    child = hold_in_child(run_dir)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "pccl_agent.apps.train", "--preset", "paper",
             "--transport", "inproc", "--epochs", "1",
             "--no-progress", "--run-dir", str(run_dir)],
            capture_output=True, text=True, timeout=120)
        resumed = subprocess.run(
            [sys.executable, "-m", "pccl_agent.apps.train", "--resume", str(run_dir)],
            capture_output=True, text=True, timeout=120)
    finally:
        child.kill()
        child.wait(10)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"in use by another train process (pid {child.pid})" in proc.stderr
    assert (run_dir / "config.yaml").read_text() == their_config
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.yaml", LOCK_NAME]
    assert resumed.returncode == 2, resumed.stderr[-2000:]  # a resume: the same refusal
    assert "in use by another train process" in resumed.stderr
