"""The grid scheduler: runs a grid's unfinished runs in parallel, resuming and reusing.

Every run is a chain of processes (``train``, then its two final evaluations), ``jobs`` runs
at a time with one core each. A finished run is skipped, one with a checkpoint resumed, one
that another grid already trained identically copied, and one missing here whose committed
record exists restored, so the same command continues an interrupted grid to the same result.

Where the processes run is a backend's business (``GridBackend``): ``LocalBackend`` starts
them on this machine; ``ray_backend.RayBackend`` runs each run as a task on a Ray cluster. The
rules above, the retry of a run whose process died (a signal, a lost worker) and the records
stay here, the same for both.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

import yaml

from pccl_agent.config import scaled_decay_epochs
from pccl_agent.research.grids import EVAL_EPISODES, LADDER, REAL_ROBOT_STANDIN, Grid, RunSpec
from pccl_agent.research.run_records import (
    eval_paths,
    is_complete,
    is_record,
    record_all,
    restore_record,
    write_record,
)
from pccl_agent.training.machine import machine_facts, source_commit


def _same_training(spec: RunSpec, run_dir: Path, eval_episodes: int) -> bool:
    """Whether the complete run in ``run_dir`` was made by exactly ``spec``'s commands: the
    same train arguments (bar the folder) and evaluations of as many goals."""
    provenance = json.loads((run_dir / "provenance.json").read_text())["spec"]
    if (provenance["reward"], provenance["curriculum"], int(provenance["seed"]),
            int(provenance["epochs"]), tuple(provenance["sets"])) != (
            spec.reward, spec.curriculum, spec.seed, spec.epochs, spec.sets):
        return False
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    if (int(config["train"]["eval_every"]) != spec.eval_every or
            int(config["curriculum"]["decay_epochs"]) !=
            scaled_decay_epochs(spec.reward, spec.epochs)):
        return False
    return all(json.loads(p.read_text())["episodes"] == eval_episodes
               for p in eval_paths(run_dir).values())


def find_identical_run(spec: RunSpec, root: Path, eval_episodes: int = EVAL_EPISODES,
                       records: Path | None = None) -> Path | None:
    """A complete run under ``root/<grid>/`` (or, failing that, a record under
    ``records/<grid>/``) that ``spec`` would only repeat (the same training and
    evaluations), e.g. an ablation row that is also a cell of a recipe's grid."""
    candidates = sorted(root.glob("*/*/provenance.json"))
    if records is not None:
        candidates += sorted(records.glob("*/*/provenance.json"))
    for provenance in candidates:
        run_dir = provenance.parent
        if not run_dir.name.startswith(".") and is_complete(run_dir) and \
                (run_dir / "config.yaml").exists() and \
                _same_training(spec, run_dir, eval_episodes):
            return run_dir
    return None


def adopt_run(source: Path, dest: Path, spec: RunSpec, root: Path) -> None:
    """Copy the finished run (or run record) ``source`` to ``dest`` as ``spec``'s: its
    provenance keeps the commit that trained it and says where it came from; nothing is
    retrained."""
    if (source / "metrics.csv").exists():
        shutil.copytree(source, dest, ignore=shutil.ignore_patterns("train.lock"))
    else:  # a record: its metrics are gzipped
        restore_record(source, dest)
    provenance = json.loads((dest / "provenance.json").read_text())
    provenance["spec"]["group"] = spec.group
    # A copy of a copy names the run that trained it, not the copy it was taken from.
    provenance.setdefault("reused_from", str(source.relative_to(root))
                          if source.is_relative_to(root) else str(source))
    (dest / "provenance.json").write_text(json.dumps(provenance, indent=2))


def commands_for(spec: RunSpec, run_dir: Path, eval_episodes: int = EVAL_EPISODES
                 ) -> list[list[str]]:
    """The remaining commands of a run: train (fresh or resumed), then each evaluation."""
    python = [sys.executable, "-m"]
    commands = []
    if not (run_dir / "summary.json").exists():
        if (run_dir / "checkpoint.pt").exists():
            commands.append([*python, "pccl_agent.apps.train", "--resume", str(run_dir),
                             "--no-progress"])
        else:
            commands.append([*python, "pccl_agent.apps.train", *spec.train_args(run_dir)])
    evals = eval_paths(run_dir)
    common = ["--checkpoint", str(run_dir), "--episodes", str(eval_episodes),
              "--ladder", LADDER, "--seed", str(spec.seed)]
    if not evals["kinematic"].exists():
        commands.append([*python, "pccl_agent.apps.evaluate", *common, "--arm-mode", "kinematic",
                         "--json", str(evals["kinematic"])])
    if not evals["standin"].exists():
        s = REAL_ROBOT_STANDIN
        commands.append([*python, "pccl_agent.apps.evaluate", *common, "--arm-mode", s["arm_mode"],
                         "--position-noise-std", str(s["position_noise_std"]),
                         "--actuation-delay", str(s["actuation_delay_s"]),
                         "--json", str(evals["standin"])])
    return commands


class _Job:
    """The remaining commands of one run, executed one after another in the background."""

    def __init__(self, spec: RunSpec, run_dir: Path, eval_episodes: int,
                 preexec_fn: Callable[[], None] | None = None) -> None:
        """Queue what ``run_dir`` still lacks of ``spec``'s commands; nothing starts yet.
        ``preexec_fn`` runs in each child before it executes (a Ray worker ties its
        children's lives to its own with it)."""
        self.spec, self.run_dir = spec, run_dir
        self.pending = commands_for(spec, run_dir, eval_episodes)
        self.proc: subprocess.Popen | None = None
        self.failed: str | None = None
        self.lost = False
        """A command was killed by a signal (the OOM killer, a kill): not the run's own
        failure, so ``run_grid`` tries it again from its checkpoint."""
        self.log: TextIO | None = None
        self.started = time.monotonic()
        self._preexec_fn = preexec_fn

    def advance(self) -> bool:
        """Start the next command if the current one ended; False once nothing is left."""
        if self.proc is not None:
            code = self.proc.poll()
            if code is None:
                return True
            if code != 0:
                what = " ".join(self.proc.args[2:4])
                self.lost = code < 0
                self.failed = f"{what} was killed by signal {-code}" if self.lost else \
                    f"{what} exited with code {code}"
                self.pending.clear()
            self.proc = None
        if not self.pending:
            if self.log is not None:
                self.log.close()
            return False
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.log is None:
            self.log = (self.run_dir / "experiment.log").open("a")
            provenance = self.run_dir / "provenance.json"
            if not provenance.exists():  # the commit and machine that started the run
                provenance.write_text(json.dumps({
                    **source_commit(), "machine": machine_facts(), "spec": {
                    "group": self.spec.group, "reward": self.spec.reward,
                    "curriculum": self.spec.curriculum, "seed": self.spec.seed,
                    "epochs": self.spec.epochs, "sets": list(self.spec.sets)}}, indent=2))
        command = self.pending.pop(0)
        self.log.write(f"$ {' '.join(command)}\n")
        self.log.flush()
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        self.proc = subprocess.Popen(command, stdout=self.log, stderr=subprocess.STDOUT,
                                     env=env, preexec_fn=self._preexec_fn)
        return True

    def stop(self) -> None:
        """End the running command (SIGTERM, then SIGKILL after 30 s) so no run outlives
        the grid; the run folder keeps its checkpoint and resumes next time."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def restore_grid_records(grid: Grid, root: Path, records: Path,
                         eval_episodes: int = EVAL_EPISODES) -> list[str]:
    """Restore the record of every spec not begun under ``root`` whose record was made by
    the same training and evaluations; return what was restored. A record that differs
    (another code's defaults, another eval size) is left alone and said so: the run is
    trained afresh."""
    restored = []
    for spec in grid.specs:
        run_dir, record = root / grid.name / spec.name, records / grid.name / spec.name
        if run_dir.exists() or not is_record(record):
            continue
        if not _same_training(spec, record, eval_episodes):
            print(f"  record {record} is not this run's training (config or evaluation "
                  f"size differ): training it afresh; the record is kept, not replaced",
                  flush=True)
            continue
        restore_record(record, run_dir)
        restored.append(f"{grid.name}/{spec.name}")
        print(f"  restore {grid.name}/{spec.name} from {record}", flush=True)
    return restored


def record_run(run_dir: Path, record_dir: Path) -> str:
    """Record a run that just completed (or was copied); return what happened, for the log.
    A failure to record is reported, never raised: it must not stop the other runs."""
    try:
        no_policy = write_record(run_dir, record_dir)
    except FileExistsError:
        return (f"not recorded: {record_dir} holds another training's record, kept (delete "
                "it to record this run)")
    except (ValueError, OSError) as exc:
        return f"not recorded: {exc}"
    return f"recorded in {record_dir}" + (f" ({no_policy})" if no_policy else "")


def drop_resume_replay(run_dir: Path) -> None:
    """Delete the replay buffer of a run whose training has finished: it was kept only so
    that an interrupted run could resume exactly (``RESUME_SETS``), and it is the largest
    file of the run (up to ~660 MB). A later ``--resume --epochs N`` still loads the
    checkpoint; it continues with an empty buffer, as the trainer does without one. Both
    layouts go: the ``replay/`` segments and the older one-file ``replay.pt``. Neither is
    ever part of a record (``run_records.RECORD_FILES``)."""
    if (run_dir / "summary.json").exists():
        (run_dir / "replay.pt").unlink(missing_ok=True)
        shutil.rmtree(run_dir / "replay", ignore_errors=True)


@dataclass
class RunOutcome:
    """How one attempt at a run ended, as a backend tells ``run_grid``."""

    spec: RunSpec
    failed: str | None = None
    """Why the attempt failed; None when the run completed."""
    lost: bool = False
    """The process running it died (a signal, a dead Ray worker or node) rather than the run
    failing by itself: worth another attempt, which resumes from its last checkpoint."""
    seconds: float = 0.0
    """Wall time of this attempt on the machine that ran it."""
    where: str = ""
    """The machine that ran it when that is not this one (a Ray node's address)."""


class GridBackend(Protocol):
    """Where ``run_grid`` runs the runs: this machine's processes, or a Ray cluster's tasks.
    A backend only runs what ``commands_for`` says a run folder still lacks and puts the
    folder at ``run_dir`` on this machine when an attempt ends; what to run, retry, record
    and report is ``run_grid``'s, so both backends give the same folders."""

    def describe(self) -> str:
        """How the runs are placed, for the grid's first line ('2 at a time')."""
        ...

    def has_room(self) -> bool:
        """Whether another run may start now."""
        ...

    def busy(self) -> bool:
        """Whether an attempt is still running."""
        ...

    def submit(self, spec: RunSpec, run_dir: Path, eval_episodes: int) -> None:
        """Start an attempt at what ``run_dir`` still lacks of ``spec``'s commands."""
        ...

    def poll(self) -> list[RunOutcome]:
        """The attempts that ended since the last call; waits up to about half a second."""
        ...

    def stop(self) -> None:
        """End every attempt still running (their folders keep their checkpoints)."""
        ...


class LocalBackend:
    """The runs as processes on this machine, ``jobs`` at a time with one core each."""

    def __init__(self, jobs: int) -> None:
        """Up to ``jobs`` runs at once."""
        self.jobs = jobs
        self.running: list[_Job] = []

    def describe(self) -> str:
        """'N at a time'."""
        return f"{self.jobs} at a time"

    def has_room(self) -> bool:
        """Fewer than ``jobs`` runs going."""
        return len(self.running) < self.jobs

    def busy(self) -> bool:
        """Whether a run is going."""
        return bool(self.running)

    def submit(self, spec: RunSpec, run_dir: Path, eval_episodes: int) -> None:
        """Start the run's first remaining command in the background."""
        job = _Job(spec, run_dir, eval_episodes)
        job.advance()
        self.running.append(job)

    def poll(self) -> list[RunOutcome]:
        """Advance every run to its next command; those with none left have ended."""
        ended = []
        for job in list(self.running):
            if not job.advance():
                self.running.remove(job)
                ended.append(RunOutcome(job.spec, job.failed, job.lost,
                                        time.monotonic() - job.started))
        if not ended:
            time.sleep(0.5)
        return ended

    def stop(self) -> None:
        """End each running command (``_Job.stop``)."""
        for job in self.running:
            job.stop()
        self.running.clear()


RETRIES = 2
"""Attempts after the first for a run whose process died (``RunOutcome.lost``): each resumes
from the run's last checkpoint, so a retry costs at most ``checkpoint_every`` epochs."""


def note_retries(run_dir: Path, retries: list[dict]) -> None:
    """Add this grid's retries of a run to its provenance (``retries``: each lost attempt's
    reason and machine), so its records and report say that it was not one attempt."""
    provenance_path = run_dir / "provenance.json"
    if not retries or not provenance_path.exists():
        return
    provenance = json.loads(provenance_path.read_text())
    provenance["retries"] = [*provenance.get("retries", []), *retries]
    provenance_path.write_text(json.dumps(provenance, indent=2))


def run_grid(grid: Grid, root: Path, jobs: int, eval_episodes: int = EVAL_EPISODES,
             reuse: bool = True, records: Path | None = None,
             backend: GridBackend | None = None, retries: int = RETRIES) -> list[str]:
    """Run every unfinished spec, ``jobs`` at a time; return the failures' descriptions.
    With ``records``, specs not begun are first restored from their records
    (``restore_grid_records``) and every run that completes is recorded there. With
    ``reuse``, a spec not begun whose identical run is complete in another grid
    (``find_identical_run``) gets a copy of it instead of a retraining. ``backend`` says
    where the runs run (default ``LocalBackend(jobs)``); a run whose process died is tried
    again up to ``retries`` times, each retry printed and noted in its provenance."""
    out = root / grid.name
    backend = backend if backend is not None else LocalBackend(jobs)
    if records is not None:
        restore_grid_records(grid, root, records, eval_episodes)
        written, policies = record_all(root, records)  # runs recorded before this code
        for name in written:
            print(f"  record {name}", flush=True)
        for name in policies:
            print(f"  add the policy to the record of {name}", flush=True)
    if reuse:
        for spec in grid.specs:
            if not (out / spec.name).exists() and \
                    (source := find_identical_run(spec, root, eval_episodes,
                                                  records)) is not None:
                adopt_run(source, out / spec.name, spec, root)
                recorded = "" if records is None else \
                    ", " + record_run(out / spec.name, records / grid.name / spec.name)
                print(f"  reuse {source} as {grid.name}/{spec.name}{recorded}", flush=True)
    todo = [s for s in grid.specs if not is_complete(out / s.name)]
    print(f"experiments: {grid.name}: {len(grid.specs)} runs, {len(grid.specs) - len(todo)} "
          f"already complete, {backend.describe()}, under {out}", flush=True)
    lost: dict[str, list[dict]] = {}
    failures: list[str] = []
    t0 = time.monotonic()
    try:
        while todo or backend.busy():
            while todo and backend.has_room():
                spec = todo.pop(0)
                print(f"  {'retry' if lost.get(spec.name) else 'start'} {spec.name}",
                      flush=True)
                backend.submit(spec, out / spec.name, eval_episodes)
            for outcome in backend.poll():
                spec, run_dir = outcome.spec, out / outcome.spec.name
                where = f" on {outcome.where}" if outcome.where else ""
                attempts = lost.setdefault(spec.name, [])
                if outcome.lost:
                    attempts.append({"attempt": len(attempts) + 1, "reason": outcome.failed,
                                     "where": outcome.where, "seconds": round(outcome.seconds,
                                                                              1)})
                    if len(attempts) <= retries:
                        print(f"  LOST {spec.name}{where} ({outcome.failed}); retry "
                              f"{len(attempts)} of {retries} resumes it from its last "
                              "checkpoint", flush=True)
                        todo.insert(0, spec)
                        continue
                note_retries(run_dir, attempts)
                status = f"FAILED ({outcome.failed})" if outcome.failed else "done"
                recorded = ""
                if outcome.failed:
                    tries = f" after {len(attempts)} attempts" if outcome.lost else ""
                    failures.append(f"{spec.name}: {outcome.failed}{tries}")
                else:
                    drop_resume_replay(run_dir)
                if not outcome.failed and records is not None and is_complete(run_dir):
                    recorded = ", " + record_run(run_dir, records / grid.name / spec.name)
                retried = f", after {len(attempts)} lost attempt(s)" if attempts else ""
                print(f"  {status} {spec.name}{where} ({outcome.seconds:.0f} s for this "
                      f"attempt, {time.monotonic() - t0:.0f} s since the grid started"
                      f"{retried}){recorded}", flush=True)
    finally:
        backend.stop()
    retried = {name: len(a) for name, a in lost.items() if a}
    if retried:
        print(f"experiments: {grid.name}: retried " + ", ".join(
            f"{name} ({n}x)" for name, n in retried.items()), flush=True)
    return failures
