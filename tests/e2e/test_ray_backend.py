"""``experiments --backend ray --address`` on a Ray head started by the tests (conftest).

One module-scoped pair of tiny grids goes through the real command line: the local backend
into one root, the Ray backend into another, with the Ray worker of one run killed (SIGKILL)
after the run's first checkpoint. The tests then check that both backends give the same
run folders, that the killed run was retried, resumed from its checkpoint and reported, and
that a finished grid is not redone. The grid itself is shrunk (``paper_grid`` patched to two
4-epoch runs that checkpoint every epoch and evaluate on 4 goals); everything else is what a
user runs.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
import time
from dataclasses import asdict
from pathlib import Path

import pytest
from run_fakes import install_fake_python

from pccl_agent.research import experiments
from pccl_agent.research.grids import METHODS, Grid, RunSpec
from pccl_agent.research.ray_backend import (
    SCRATCH,
    _stage,
    attempt,
    pack,
    rewrite_paths,
    scratch_key,
    unpack,
)
from pccl_agent.research.run_records import is_complete

TINY = ("train.eval_goals=4", "train.checkpoint_every=1")
GRID = Grid("paper-4ep", [RunSpec(f"dense/{m}", "dense", c, 0, 4, 2, TINY)
                          for m, c in METHODS.items()])
KILLED = "dense-pccl-s0"
SLOW = pytest.mark.slow
ARGS = ["--seeds", "1", "--epochs", "4", "--eval-episodes", "4", "--records", ""]


def _train_process(run_dir: Path) -> tuple[int, int] | None:
    """(pid, parent pid) of the train process writing ``run_dir``, if one is running."""
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes().split(b"\0")
            if b"pccl_agent.apps.train" in cmdline and str(run_dir).encode() in cmdline:
                parent = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
                return int(proc.name), parent
        except (OSError, ValueError):
            continue
    return None


def _kill_worker_after_first_checkpoint(run_dir: Path, killed: dict, stop: threading.Event
                                        ) -> None:
    """Once ``run_dir`` has a checkpoint and no summary, SIGKILL the Ray worker whose
    task trains it (the train process's parent): a worker dying mid-run."""
    while not stop.is_set():
        if (run_dir / "checkpoint.pt").exists() and not (run_dir / "summary.json").exists():
            found = _train_process(run_dir)
            if found is not None:
                worker = found[1]
                if b"ray" in Path(f"/proc/{worker}/cmdline").read_bytes():
                    os.kill(worker, signal.SIGKILL)
                    killed["worker"] = worker
                    return
        time.sleep(0.05)


@pytest.fixture(scope="module")
def grids(ray_head: str, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Both backends' run of the tiny grid: roots, exit codes, output and the killed pid."""
    base = tmp_path_factory.mktemp("ray-grid")
    patch = pytest.MonkeyPatch()
    patch.setattr(experiments, "paper_grid", lambda *a, **k: GRID)
    try:
        local = experiments.main([*ARGS, "--root", str(base / "local"), "--report",
                                  str(base / "local-report")])
        out = base / "ray" / GRID.name
        scratch = Path("/tmp") / SCRATCH / scratch_key(out) / KILLED
        killed: dict = {}
        stop = threading.Event()
        watcher = threading.Thread(target=_kill_worker_after_first_checkpoint,
                                   args=(scratch, killed, stop), daemon=True)
        watcher.start()
        capture = base / "ray-output.txt"
        with capture.open("w") as sink, contextlib.redirect_stdout(sink):
            ray_status = experiments.main([
                *ARGS, "--backend", "ray", "--address", ray_head, "--root",
                str(base / "ray"), "--report", str(base / "ray-report")])
        stop.set()
        watcher.join(5)
    finally:
        patch.undo()
    return {"base": base, "local": local, "ray": ray_status, "killed": killed,
            "output": capture.read_text()}


def _comparable(path: Path) -> dict:
    """A run file without what differs between two identical trainings: time and place."""
    data = json.loads(path.read_text())
    for key in ("wall_s", "run_dir", "checkpoint", "resumes"):
        data.pop(key, None)
    return data


@SLOW
@pytest.mark.timeout(500)  # it pays for the module's grids: ~3 min on a busy machine
def test_both_backends_finish_and_report(grids: dict) -> None:
    assert grids["local"] == 0 and grids["ray"] == 0, grids["output"]
    for backend in ("local", "ray"):
        cells = json.loads((grids["base"] / f"{backend}-report" / "summary.json").read_text()
                           )["grids"][GRID.name]["cells"]
        assert set(cells) == {"dense/ddpg", "dense/pccl"}
        assert all(c["seeds"] == [0] for c in cells.values())


@SLOW
def test_the_ray_runs_are_the_local_runs(grids: dict) -> None:
    base = grids["base"]
    for spec in GRID.specs:
        local, ray = base / "local" / GRID.name / spec.name, base / "ray" / GRID.name / spec.name
        assert is_complete(ray)
        for name in ("summary.json", "eval_kinematic.json", "eval_real_standin.json"):
            assert _comparable(ray / name) == _comparable(local / name), (spec.name, name)
        # the files name the folder the run lives in here, not the worker's scratch
        assert json.loads((ray / "summary.json").read_text())["run_dir"] == str(ray)
        assert SCRATCH not in (ray / "config.yaml").read_text()
        assert (ray / "metrics.csv").exists() and (ray / "checkpoint.pt").exists()
        assert not (ray / "replay").exists()  # dropped once complete, as locally


@SLOW
def test_the_killed_worker_was_retried_resumed_and_reported(grids: dict) -> None:
    assert "worker" in grids["killed"], "the watcher found no run to kill"
    run = grids["base"] / "ray" / GRID.name / KILLED
    (retry,) = json.loads((run / "provenance.json").read_text())["retries"]
    assert "the Ray worker running it died" in retry["reason"]
    (resume,) = json.loads((run / "summary.json").read_text())["resumes"]
    assert resume["epoch"] < GRID.specs[1].epochs and resume["replay_restored"]
    log = (run / "experiment.log").read_text()
    assert "pccl_agent.apps.train --resume" in log
    assert f"LOST {KILLED}" in grids["output"]
    # and the report says so, beside the run
    cells = json.loads((grids["base"] / "ray-report" / "summary.json").read_text())[
        "grids"][GRID.name]["cells"]
    (entry,) = cells["dense/pccl"]["runs"]
    assert len(entry["retries"]) == 1 and cells["dense/ddpg"]["runs"][0]["retries"] == []
    assert "retried after 1 lost attempt(s)" in (
        grids["base"] / "ray-report" / "README.md").read_text()
    assert f"retried {KILLED} (1x)" in grids["output"]
    assert not (Path("/tmp") / SCRATCH / scratch_key(run.parent) / KILLED).exists()


@SLOW
def test_a_finished_ray_grid_is_not_redone(grids: dict, ray_head: str,
                                           monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(experiments, "paper_grid", lambda *a, **k: GRID)
    root = grids["base"] / "ray"
    stamps = {p: p.stat().st_mtime_ns for p in root.rglob("summary.json")}
    assert experiments.main([*ARGS, "--backend", "ray", "--address", ray_head, "--root",
                             str(root), "--report", ""]) == 0
    assert "2 runs, 2 already complete" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


def test_bad_addresses_are_refused_in_one_line(capsys: pytest.CaptureFixture,
                                               tmp_path: Path) -> None:
    safe = ["--root", str(tmp_path), "--records", "", "--report", ""]
    assert experiments.main(["--backend", "ray", "--address", "nohost", *safe]) == 2
    assert "--address must be HOST:PORT" in capsys.readouterr().err
    assert experiments.main(["--address", "127.0.0.1:1", *safe]) == 2  # local backend
    assert "are for --backend ray" in capsys.readouterr().err
    assert experiments.main(["--backend", "ray", "--address", "127.0.0.1:1", *safe]) == 3
    err = capsys.readouterr().err
    assert "no Ray cluster answers at 127.0.0.1:1" in err and len(err.splitlines()) == 1
    assert experiments.main(["--backend", "ray", "--runtime-env", str(tmp_path / "no.yaml"),
                             *safe]) == 2
    assert "No such file" in capsys.readouterr().err
    assert experiments.main(["--backend", "ray", "--shared-root", "rel/path", *safe]) == 2
    assert "--shared-root must be an absolute path" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# -- one attempt's folder handling, without a cluster (the stand-in interpreter trains) --
@pytest.fixture
def fake_python(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    return install_fake_python(tmp_path, monkeypatch)


SPEC = RunSpec("dense/pccl", "dense", "pccl", 0, 5, 5)


@pytest.mark.timeout(60)
def test_an_attempt_in_scratch_ships_the_folder_and_keeps_nothing(fake_python: Path,
                                                                   tmp_path: Path) -> None:
    scratch = tmp_path / "worker"
    result = attempt(asdict(SPEC), "grid-key", 3, None, str(scratch), None)
    assert result["failed"] is None and not result["lost"]
    worked_in = scratch / SCRATCH / "grid-key" / SPEC.name
    assert result["run_dir"] == str(worked_in) and not worked_in.parent.exists()
    here = tmp_path / "head" / "runs" / "paper-5ep" / SPEC.name
    unpack(result["folder"], here)
    rewrite_paths(here, result["run_dir"], str(here))
    assert is_complete(here) and not (here / "replay").exists()
    assert json.loads((here / "summary.json").read_text())["run_dir"] == str(here)
    assert "provenance.json" in {p.name for p in here.iterdir()}
    # the head's folder goes back out with the next attempt: it resumes, not restarts
    (here / "summary.json").unlink()
    again = attempt(asdict(SPEC), "grid-key", 3, pack(here), str(scratch), None)
    unpack(again["folder"], tmp_path / "back")
    assert "pccl_agent.apps.train --resume" in (tmp_path / "back" / "experiment.log").read_text()


@pytest.mark.timeout(60)
def test_an_attempt_on_a_shared_disk_writes_in_place(fake_python: Path,
                                                     tmp_path: Path) -> None:
    shared = tmp_path / "shared" / "paper-5ep" / SPEC.name
    result = attempt(asdict(SPEC), "k", 3, None, str(tmp_path / "worker"), str(shared))
    assert "folder" not in result and is_complete(shared)
    assert not (tmp_path / "worker").exists()


def test_a_dead_attempts_scratch_is_kept_unless_the_head_holds_more(tmp_path: Path) -> None:
    staged = tmp_path / "scratch" / "run"
    staged.mkdir(parents=True)
    (staged / "experiment.log").write_text("the attempt that died\n")
    _stage(staged, None)  # nothing from the head: resume what the dead attempt left
    assert (staged / "experiment.log").exists()
    head = tmp_path / "head"
    head.mkdir()
    (head / "summary.json").write_text("{}")  # the head's copy finished training
    _stage(staged, pack(head))
    assert (staged / "summary.json").exists() and not (staged / "experiment.log").exists()


def test_paths_are_rewritten_as_each_file_spells_them(tmp_path: Path) -> None:
    worker = 'C:\\tmp\\run "1"'
    (tmp_path / "summary.json").write_text(json.dumps({"run_dir": worker}))
    (tmp_path / "config.yaml").write_text("train:\n  run_dir: /w/run\n")
    rewrite_paths(tmp_path, worker, "/head/run")
    assert json.loads((tmp_path / "summary.json").read_text())["run_dir"] == "/head/run"
    rewrite_paths(tmp_path, "/w/run", "/head/run")
    assert "run_dir: /head/run" in (tmp_path / "config.yaml").read_text()
