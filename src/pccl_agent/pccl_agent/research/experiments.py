"""``experiments``: the paper's grid (reward x method x seeds) and our ablations, then the report.

Every run is one ``train --transport inproc`` process (one core each, ``--jobs`` at a time),
followed by its final evaluations: the greedy policy on 100 fresh goals at the precision
ladder 0.01/0.02/0.05/0.10 (and its own e_m), once on the kinematic arm and once on the
dynamic arm with sensor noise and actuation latency (our stand-in for the paper's real
robot; see ``REAL_ROBOT_STANDIN``). Finished runs are never redone: a run folder with its
summary and both evaluations is skipped, one with only a checkpoint is resumed, so the same
command continues an interrupted grid, to the same result (``RESUME_SETS``). ``--quick`` is
a ~10 minute first look.

Each finished run is also written as a small record under ``docs/results/runs/`` (committed;
see ``run_records``), and a run missing from ``--root`` whose record is there is restored
rather than retrained, so the grid grows across machines and fresh clones.

``--recipe precise`` runs the same grid on the best recipe found (``train --preset
precise``, per reward): the paper's question asked of a recipe that learns to 2 cm. A run
that another grid already finished with the same training and evaluations (an ablation row
that is also a cell here) is copied, with its provenance, instead of retrained.

Shortened runs (``--epochs`` below the paper's 3000) scale the curriculum's decay length
with them (dense 1000 -> epochs/3, sparse 2500 -> 5 epochs/6), so the schedule keeps its
shape; the report labels such runs.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from pccl_agent.apps.evaluate import DEFAULT_LADDER
from pccl_agent.config import PAPER_EPOCHS, PRESET_EPOCHS, scaled_decay_epochs
from pccl_agent.research.recipes import ABLATIONS, RECIPE_REVISIONS, RECIPES, recipe_sets
from pccl_agent.research.run_records import (
    DEFAULT_RECORDS,
    eval_paths,
    is_complete,
    is_record,
    record_all,
    restore_record,
    write_record,
)
from pccl_agent.training.machine import machine_facts, source_commit

METHODS = {"ddpg": "none", "pccl": "pccl"}
"""Method -> ``train --curriculum``: the multi-goal DDPG baseline at fixed e_m, and PCCL."""
REWARDS = ("dense", "sparse")
LADDER = ",".join(f"{e:g}" for e in DEFAULT_LADDER)
"""The precisions every final evaluation reports (``evaluate --ladder``), besides e_m."""
REAL_ROBOT_STANDIN = {"arm_mode": "dynamic", "position_noise_std": 0.002,
                      "actuation_delay_s": 0.05}
"""Table III's 'real' column here: the dynamic arm (servos, gravity, settling), joint
readings with Gaussian noise of 0.002 rad (about 2 mm at the tool) and a 50 ms dead time
before each command starts moving. A stand-in, not a real UR5e."""
EVAL_EPISODES = 100
RESUME_SETS = ("train.persist_replay=true", "train.checkpoint_every=100")
"""Every grid run saves its replay buffer with each checkpoint, so a run stopped part-way
(the session ending, a SIGTERM) resumes to the very result an unbroken run gives
(tests/test_train_e2e.py) instead of continuing with an empty buffer. Every 100 epochs, not
10: a paper-grid buffer fills to ~3 M transitions (660 MB, a 1.7 s save in the replay
benchmark, docs/benchmarks.md "Replay persistence"), so its ~30 saves cost under a minute
of a ~35 min run, where every 10 epochs would cost ~10 times that; an interrupt loses at most
100 epochs (~1 min). Neither setting changes what an unbroken run learns. The replay is deleted
once the run completes."""


@dataclass(frozen=True)
class RunSpec:
    """One training run of the grid and the ``train`` arguments that make it."""

    group: str
    """Row of the report: 'dense/pccl', 'sparse/ddpg', or an ablation's name."""
    reward: str
    curriculum: str
    seed: int
    epochs: int
    eval_every: int
    sets: tuple[str, ...] = ()
    """Extra ``--set SECTION.FIELD=VALUE`` items (ablations)."""

    @property
    def name(self) -> str:
        return f"{self.group.replace('/', '-')}-s{self.seed}"

    def train_args(self, run_dir: Path) -> list[str]:
        decay = scaled_decay_epochs(self.reward, self.epochs)
        args = ["--transport", "inproc", "--reward", self.reward,
                "--curriculum", self.curriculum, "--seed", str(self.seed),
                "--epochs", str(self.epochs), "--eval-every", str(self.eval_every),
                "--decay-epochs", str(decay), "--run-dir", str(run_dir), "--no-progress"]
        for item in (*RESUME_SETS, *self.sets):  # a spec's own sets come last and win
            args += ["--set", item]
        return args


@dataclass
class Grid:
    """A named set of runs, written under ``root/<name>``."""

    name: str
    specs: list[RunSpec] = field(default_factory=list)


def paper_grid(seeds: int, epochs: int, eval_every: int, recipe: str = "paper") -> Grid:
    """Reward {dense, sparse} x method {ddpg, pccl} x seeds 0..seeds-1, on ``recipe``: the
    paper's question (does the curriculum beat the fixed-precision baseline?) asked of the
    paper's recipe, or of one that learns to the precision asked."""
    # Seed-major: an interrupted grid has every cell at its first seeds, not some cells full.
    specs = [RunSpec(f"{reward}/{method}", reward, curriculum, seed, epochs, eval_every,
                     recipe_sets(recipe, reward))
             for seed in range(seeds) for reward in REWARDS
             for method, curriculum in METHODS.items()]
    if recipe == "paper":
        name = "paper" if epochs == PAPER_EPOCHS else f"paper-{epochs}ep"
    else:
        revision = RECIPE_REVISIONS.get(recipe, 1)
        name = f"paper-{recipe}{f'-v{revision}' if revision > 1 else ''}-{epochs}ep"
    return Grid(name, specs)


_PAPER_GRID_NAME = re.compile(
    r"paper(?:-(?P<recipe>[a-z][a-z0-9_]*)(?:-v(?P<revision>\d+))?)?-(?P<epochs>\d+)ep")


def parse_paper_grid_name(name: str) -> tuple[str, int, int] | None:
    """(recipe, revision, epochs) of a paper grid's folder name as ``paper_grid`` writes it
    ('paper', 'paper-1500ep', 'paper-precise-1500ep', 'paper-precise-v2-1500ep'), or None
    for any other name."""
    if name == "paper":
        return "paper", 1, PAPER_EPOCHS
    match = _PAPER_GRID_NAME.fullmatch(name)
    if match is None:
        return None
    return (match["recipe"] or "paper", int(match["revision"] or 1), int(match["epochs"]))


def ablation_grid(seeds: int, epochs: int, eval_every: int,
                  names: Iterable[str] | None = None) -> Grid:
    chosen = list(names) if names else list(ABLATIONS)
    unknown = [n for n in chosen if n not in ABLATIONS]
    if unknown:
        raise ValueError(f"unknown ablation(s) {unknown}; known: {sorted(ABLATIONS)}")
    specs = [RunSpec(name, *ABLATIONS[name][:2], seed, epochs, eval_every, ABLATIONS[name][2])
             for name in chosen for seed in range(seeds)]
    return Grid(f"ablations-{epochs}ep", specs)


# -- running -------------------------------------------------------------------------------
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
        self.spec, self.run_dir = spec, run_dir
        self.pending = commands_for(spec, run_dir, eval_episodes)
        self.proc: subprocess.Popen | None = None
        self.failed: str | None = None
        self.log = None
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
    checkpoint; it continues with an empty buffer, as the trainer does without one."""
    if (run_dir / "summary.json").exists():
        (run_dir / "replay.pt").unlink(missing_ok=True)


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="experiments", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Examples:\n  experiments --quick\n  experiments --seeds 10    # the full grid\n"
               "  experiments --recipe precise --seeds 3   # the grid on the best recipe\n"
               "  experiments --grid ablations --epochs 600 --seeds 1\n"
               "Run it again to continue: finished runs are skipped, unfinished ones resumed.")
    p.add_argument("--grid", choices=("paper", "ablations"), default="paper",
                   help="the paper's reward x method grid, or the ablation rows (options "
                        "beyond the paper, one changed config per row; see --list)")
    p.add_argument("--recipe", choices=RECIPES, default="paper",
                   help="the paper grid's training recipe: the paper's own, or a train "
                        "preset's per-reward config (default: %(default)s; 'precise' runs "
                        f"{PRESET_EPOCHS} epochs unless --epochs says otherwise)")
    p.add_argument("--no-reuse", action="store_true",
                   help="retrain a run even when an identical finished one exists in another "
                        "grid (by default it is copied, with its provenance)")
    p.add_argument("--list", action="store_true", help="list the ablation rows and exit")
    p.add_argument("--quick", action="store_true",
                   help="a first look in about 10 minutes: 1 seed, 150 epochs")
    p.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (paper: 10)")
    p.add_argument("--epochs", type=int, default=None, help="epochs per run (paper: 3000)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="evaluation period in epochs (default: epochs/30, at least 10)")
    p.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES,
                   help="goals of each final evaluation (default %(default)s)")
    p.add_argument("--only", default="", metavar="NAME,...",
                   help="ablations: only these rows (default all)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="runs at a time, one process each (default: the CPU count)")
    p.add_argument("--root", default="runs/experiments", help="where run folders go")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), metavar="DIR",
                   help="committed run records: finished runs are recorded here and "
                        "missing ones restored from here ('' for neither; default "
                        "%(default)s)")
    p.add_argument("--report", default="docs/results", metavar="DIR",
                   help="write the report here when done ('' for none)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        for name, (reward, curriculum, sets) in ABLATIONS.items():
            print(f"{name:44s} {reward:6s} {curriculum:8s} {' '.join(sets) or '(paper)'}")
        return 0

    def pick(value: int | None, default: int) -> int:
        return default if value is None else value

    if args.recipe != "paper" and args.grid != "paper":
        print("experiments: --recipe is for the paper grid (ablation rows name their own "
              "config)", file=sys.stderr)
        return 2
    seeds = pick(args.seeds, 1 if args.quick else 10)
    full_epochs = PAPER_EPOCHS if args.recipe == "paper" else PRESET_EPOCHS
    epochs = pick(args.epochs, 150 if args.quick else full_epochs)
    eval_every = pick(args.eval_every, max(10, epochs // 30))
    for name, value in (("--seeds", seeds), ("--epochs", epochs), ("--eval-every", eval_every),
                        ("--jobs", args.jobs), ("--eval-episodes", args.eval_episodes)):
        if value < 1:
            print(f"experiments: {name} must be >= 1, got {value}", file=sys.stderr)
            return 2
    try:
        grid = paper_grid(seeds, epochs, eval_every, args.recipe) if args.grid == "paper" else \
            ablation_grid(seeds, epochs, eval_every,
                          [n for n in args.only.split(",") if n] or None)
    except ValueError as exc:
        print(f"experiments: {exc}", file=sys.stderr)
        return 2
    root = Path(args.root)
    records = Path(args.records) if args.records else None
    failures = run_grid(grid, root, args.jobs, args.eval_episodes, reuse=not args.no_reuse,
                        records=records)
    for failure in failures:
        print(f"experiments: FAILED {failure}", file=sys.stderr)
    if args.report:
        from pccl_agent.research.report import write_report

        write_report(root, Path(args.report), records=records)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
