"""The local scheduler's rules, fast: what it skips, resumes, retries and reports.

The runs' processes are a stand-in interpreter (``run_fakes.FAKE_PYTHON``) that answers the real
``commands_for`` command lines in a fraction of a second: ``train`` writes a checkpoint, a
replay folder and its summary (or dies as the run folder's ``behave`` file says), ``evaluate``
writes its JSON. Everything else, ``commands_for``, ``_Job``, ``LocalBackend`` and
``run_grid``, is the code ``experiments`` runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from run_fakes import install_fake_python

from pccl_agent.research.grids import Grid, RunSpec
from pccl_agent.research.run_records import is_complete
from pccl_agent.research.scheduler import LocalBackend, RunOutcome, note_retries, run_grid


@pytest.fixture
def fake_python(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Make ``commands_for`` start the stand-in interpreter instead of this Python."""
    return install_fake_python(tmp_path, monkeypatch)


def _grid(*names: str) -> Grid:
    return Grid("paper-5ep", [RunSpec(f"dense/{n}", "dense", "pccl", 0, 5, 5) for n in names])


def _commands(run: Path) -> list[str]:
    """The module and first flag of each command the run's log shows, in order."""
    return [" ".join(line.split()[3:5]) for line in (run / "experiment.log").read_text()
            .splitlines() if line.startswith("$ ")]


def test_finished_runs_are_skipped_checkpointed_ones_resumed_new_ones_started(
        fake_python: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    grid = _grid("done", "halfway", "new")
    out = tmp_path / "runs" / grid.name
    done, halfway, new = (out / s.name for s in grid.specs)
    done.mkdir(parents=True)
    for name in ("summary.json", "eval_kinematic.json", "eval_real_standin.json"):
        (done / name).write_text("{}")
    halfway.mkdir()
    (halfway / "checkpoint.pt").write_text("epoch 3")
    assert run_grid(grid, tmp_path / "runs", jobs=2, eval_episodes=7, reuse=False) == []
    printed = capsys.readouterr().out
    assert "3 runs, 1 already complete, 2 at a time" in printed
    assert not (done / "experiment.log").exists()  # not touched
    assert _commands(halfway) == ["pccl_agent.apps.train --resume",
                                  "pccl_agent.apps.evaluate --checkpoint",
                                  "pccl_agent.apps.evaluate --checkpoint"]
    assert _commands(new)[0] == "pccl_agent.apps.train --preset"
    for run in (halfway, new):
        assert is_complete(run)
        assert json.loads((run / "eval_kinematic.json").read_text())["episodes"] == 7
        assert not (run / "replay").exists()  # dropped once the run completed
        provenance = json.loads((run / "provenance.json").read_text())
        assert provenance["spec"]["group"].startswith("dense/")
        assert "retries" not in provenance
    assert "retried" not in printed


def test_a_run_killed_by_a_signal_is_retried_from_its_checkpoint_and_noted(
        fake_python: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    grid = _grid("flaky")
    run = tmp_path / "runs" / grid.name / grid.specs[0].name
    run.mkdir(parents=True)
    (run / "behave").write_text("die-once")
    assert run_grid(grid, tmp_path / "runs", jobs=1, eval_episodes=3, reuse=False) == []
    assert is_complete(run)
    # the first attempt died after its checkpoint: the retry resumed it
    assert _commands(run)[:2] == ["pccl_agent.apps.train --preset",
                                  "pccl_agent.apps.train --resume"]
    (retry,) = json.loads((run / "provenance.json").read_text())["retries"]
    assert retry["attempt"] == 1 and "killed by signal 9" in retry["reason"]
    printed = capsys.readouterr().out
    assert "LOST dense-flaky-s0 (pccl_agent.apps.train --preset was killed by signal 9); " \
           "retry 1 of 2" in printed
    assert "retry dense-flaky-s0" in printed
    assert "after 1 lost attempt(s)" in printed
    assert "retried dense-flaky-s0 (1x)" in printed


def test_a_run_that_keeps_dying_fails_after_its_retries(
        fake_python: Path, tmp_path: Path) -> None:
    grid = _grid("doomed")
    run = tmp_path / "runs" / grid.name / grid.specs[0].name
    run.mkdir(parents=True)
    (run / "behave").write_text("die-always")
    failures = run_grid(grid, tmp_path / "runs", jobs=1, eval_episodes=3, reuse=False,
                        retries=1)
    assert failures == ["dense-doomed-s0: pccl_agent.apps.train --resume was killed by "
                        "signal 9 after 2 attempts"]
    assert len(_commands(run)) == 2  # the first attempt and one retry, nothing more
    assert len(json.loads((run / "provenance.json").read_text())["retries"]) == 2


def test_a_run_that_fails_by_itself_is_not_retried(fake_python: Path, tmp_path: Path) -> None:
    grid = _grid("broken", "fine")
    run = tmp_path / "runs" / grid.name / grid.specs[0].name
    run.mkdir(parents=True)
    (run / "behave").write_text("fail")
    failures = run_grid(grid, tmp_path / "runs", jobs=2, eval_episodes=3, reuse=False)
    assert failures == ["dense-broken-s0: pccl_agent.apps.train --preset exited with code 3"]
    assert _commands(run) == ["pccl_agent.apps.train --preset"]  # once: it would fail again
    assert is_complete(tmp_path / "runs" / grid.name / grid.specs[1].name)  # others go on


class ScriptedBackend:
    """A backend whose attempts end as a script says: the seam ``run_grid`` drives."""

    def __init__(self, script: list[RunOutcome | None]) -> None:
        self.script, self.submitted, self.queue = script, [], []

    def describe(self) -> str:
        return "scripted"

    def has_room(self) -> bool:
        return not self.queue

    def busy(self) -> bool:
        return bool(self.queue)

    def submit(self, spec: RunSpec, run_dir: Path, eval_episodes: int) -> None:
        self.submitted.append(spec.name)
        self.queue.append((spec, run_dir))

    def poll(self) -> list[RunOutcome]:
        spec, run_dir = self.queue.pop()
        scripted = self.script.pop(0)
        if scripted is None:  # the run completes: its folder lands here, as Ray's would
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "provenance.json").write_text("{}")
            for name in ("summary.json", "eval_kinematic.json", "eval_real_standin.json"):
                (run_dir / name).write_text("{}")
            return [RunOutcome(spec, seconds=2.0, where="10.0.0.7")]
        return [scripted]

    def stop(self) -> None:
        self.queue.clear()


def test_a_backends_lost_attempt_is_retried_and_its_node_reported(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    grid = _grid("remote")
    spec = grid.specs[0]
    backend = ScriptedBackend([RunOutcome(spec, "WorkerCrashedError: the Ray worker died",
                                          lost=True), None])
    assert run_grid(grid, tmp_path, jobs=1, reuse=False, backend=backend) == []
    assert backend.submitted == [spec.name, spec.name]
    provenance = json.loads((tmp_path / grid.name / spec.name / "provenance.json").read_text())
    assert provenance["retries"] == [{"attempt": 1, "where": "", "seconds": 0.0,
                                      "reason": "WorkerCrashedError: the Ray worker died"}]
    printed = capsys.readouterr().out
    assert "scripted, under" in printed
    assert f"done {spec.name} on 10.0.0.7 (2 s for this attempt" in printed


def test_retries_add_to_those_a_run_already_had(tmp_path: Path) -> None:
    (tmp_path / "provenance.json").write_text(json.dumps({"retries": [{"attempt": 1}]}))
    note_retries(tmp_path, [{"attempt": 1, "reason": "x"}])
    note_retries(tmp_path, [])
    assert len(json.loads((tmp_path / "provenance.json").read_text())["retries"]) == 2
    note_retries(tmp_path / "missing", [{"attempt": 1}])  # no provenance: nothing to note


def test_the_local_backend_counts_its_slots() -> None:
    backend = LocalBackend(jobs=2)
    assert backend.describe() == "2 at a time" and backend.has_room() and not backend.busy()
