"""The grid scheduler: runs a grid's unfinished runs in parallel, resuming and reusing.

Every run is a chain of processes (``train``, then its two final evaluations), ``jobs`` runs
at a time with one core each. A finished run is skipped, one with a checkpoint resumed, one
that another grid already trained identically copied, and one missing here whose committed
record exists restored, so the same command continues an interrupted grid to the same result.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import TextIO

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

    def __init__(self, spec: RunSpec, run_dir: Path, eval_episodes: int) -> None:
        """Queue what ``run_dir`` still lacks of ``spec``'s commands; nothing starts yet."""
        self.spec, self.run_dir = spec, run_dir
        self.pending = commands_for(spec, run_dir, eval_episodes)
        self.proc: subprocess.Popen | None = None
        self.failed: str | None = None
        self.log: TextIO | None = None
        self.started = time.monotonic()

    def advance(self) -> bool:
        """Start the next command if the current one ended; False once nothing is left."""
        if self.proc is not None:
            code = self.proc.poll()
            if code is None:
                return True
            if code != 0:
                self.failed = f"{' '.join(self.proc.args[2:4])} exited with code {code}"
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
                                     env=env)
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


def run_grid(grid: Grid, root: Path, jobs: int, eval_episodes: int = EVAL_EPISODES,
             reuse: bool = True, records: Path | None = None) -> list[str]:
    """Run every unfinished spec, ``jobs`` at a time; return the failures' descriptions.
    With ``records``, specs not begun are first restored from their records
    (``restore_grid_records``) and every run that completes is recorded there. With
    ``reuse``, a spec not begun whose identical run is complete in another grid
    (``find_identical_run``) gets a copy of it instead of a retraining."""
    out = root / grid.name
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
          f"already complete, {jobs} at a time, under {out}", flush=True)
    running: list[_Job] = []
    failures: list[str] = []
    t0 = time.monotonic()
    try:
        while todo or running:
            while todo and len(running) < jobs:
                spec = todo.pop(0)
                job = _Job(spec, out / spec.name, eval_episodes)
                print(f"  start {spec.name}", flush=True)
                if job.advance():
                    running.append(job)
            for job in list(running):
                if not job.advance():
                    running.remove(job)
                    status = f"FAILED ({job.failed})" if job.failed else "done"
                    recorded = ""
                    if job.failed:
                        failures.append(f"{job.spec.name}: {job.failed}")
                    else:
                        drop_resume_replay(job.run_dir)
                    if not job.failed and records is not None and is_complete(job.run_dir):
                        recorded = ", " + record_run(job.run_dir,
                                                     records / grid.name / job.spec.name)
                    now = time.monotonic()
                    print(f"  {status} {job.spec.name} ({now - job.started:.0f} s for this "
                          f"run, {now - t0:.0f} s since the grid started){recorded}",
                          flush=True)
            time.sleep(0.5)
    finally:
        for job in running:
            job.stop()
    return failures
