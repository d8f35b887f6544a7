"""Runs as measured: the run folders ``experiments`` wrote and their committed records
(``run_records``) read back, and the summary of a group of them that the results report
and its summary.json show (``report`` turns these into markdown and figures).

``python -m pccl_agent.research.run_stats RUN...``
prints the per-run table of docs/benchmarks.md."""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pccl_agent.apps.evaluate import DEFAULT_LADDER as LADDER
from pccl_agent.research.run_records import EVAL_FILES, read_metrics_text
from pccl_agent.research.statistics import mean_std
from pccl_msgs_py.exit_codes import EXIT_OK


@dataclass
class Run:
    """One finished or unfinished run folder, as measured."""

    path: Path
    group: str
    reward: str
    seed: int
    config: dict[str, Any]
    provenance: dict[str, Any]
    metrics: list[dict[str, str]] = field(default_factory=list)
    summary: dict[str, Any] | None = None
    evals: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.summary is not None and {"kinematic", "standin"} <= set(self.evals)

    @property
    def epochs_run(self) -> int:
        return len(self.metrics)

    @property
    def em(self) -> float:
        return float(self.config["curriculum"]["em"])

    def rung(self, which: str, epsilon: float) -> dict[str, Any]:
        for r in self.evals[which]["results"]:
            if math.isclose(r["epsilon"], epsilon):
                return r
        raise KeyError(f"{self.path}: no evaluation at epsilon {epsilon}")


def _read_json(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.exists() else None


def _load_run(path: Path) -> Run | None:
    """A run folder or a run record (``run_records``) as a Run; None without a config."""
    config_path = path / "config.yaml"
    if not config_path.exists():
        return None
    provenance = json.loads((path / "provenance.json").read_text())
    spec = provenance["spec"]
    run = Run(path, spec["group"], spec["reward"], int(spec["seed"]),
              yaml.safe_load(config_path.read_text()), provenance)
    if (metrics := read_metrics_text(path)) is not None:
        run.metrics = list(csv.DictReader(io.StringIO(metrics)))
    run.summary = _read_json(path / "summary.json")
    for which, name in EVAL_FILES.items():
        data = _read_json(path / name)
        if data is not None:
            run.evals[which] = data
    return run


def load_runs(grid_dir: Path, records_dir: Path | None = None) -> list[Run]:
    """Every run of a grid that has its provenance (started by ``experiments``): the run
    folders under ``grid_dir``, and the records under ``records_dir`` of runs that have no
    folder there (a fresh clone has only the records)."""
    def runs_in(directory: Path | None) -> dict[str, Path]:
        if directory is None or not directory.is_dir():
            return {}
        return {p.name: p for p in directory.iterdir()
                if not p.name.startswith(".") and (p / "provenance.json").exists()}

    paths = {**runs_in(records_dir), **runs_in(grid_dir)}  # a run folder wins over a record
    runs = [_load_run(paths[name]) for name in sorted(paths)]
    return [run for run in runs if run is not None]


REACH_THRESHOLDS = (0.25, 0.9)
"""Evaluation successes at e_m that count as 'learning' and 'learned' for the time-to-learn
table: the paper's claim is speed, and a final success alone does not say which method got
there first (0.25 is within reach of the paper recipe's runs here, 0.9 of the precise
recipe's)."""


def first_reach(run: Run, threshold: float) -> dict[str, float] | None:
    """Epoch (1-based), env steps and training wall time after the first evaluation of
    ``run`` at or above ``threshold``; None if no evaluation got there."""
    for row in run.metrics:
        if row.get("eval_success") not in (None, "") and \
                float(row["eval_success"]) >= threshold - 1e-9:
            return {"epoch": int(row["epoch"]) + 1, "env_steps": float(row["env_steps"]),
                    "wall_s": float(row["wall_s"])}
    return None


def run_machine(run: Run) -> str:
    """The CPU a run trained on, from its provenance (runs before 2026-12-17 did not
    record it)."""
    return run.provenance.get("machine", {}).get("cpu", "not recorded")


def run_resumes(run: Run) -> list[dict[str, Any]] | None:
    """Where a run was stopped and continued (``Trainer.restore``), or None where its
    training summary predates the resume history (runs trained before 2026-12-18)."""
    resumes = (run.summary or {}).get("resumes")
    return None if resumes is None else list(resumes)


HELD_OUT_FIRST_SEED = 10
"""Seeds below it tune recipes; seeds from it on are trained only after a recipe is fixed,
so their figures are the held-out ones."""


def _ladders(done: list[Run]) -> dict[str, Any]:
    """Success at every rung of the ladder, on both arms, over ``done``."""
    return {f"ladder_{which}": {f"{eps:g}": mean_std([r.rung(which, eps)["success_rate"]
                                                      for r in done]) for eps in LADDER}
            for which in ("kinematic", "standin")}


def seed_set_summary(done: list[Run]) -> dict[str, Any]:
    """The headline figures of some complete runs of one group (tuning or held-out seeds)."""
    return {"seeds": [r.seed for r in done], **_ladders(done),
            "wall_s": mean_std([float(r.summary["wall_s"]) for r in done]),
            "env_steps": mean_std([float(r.summary["env_steps"]) for r in done])}


def cell_summary(runs: list[Run]) -> dict[str, Any]:
    """The summary.json entry of one group (all its complete runs, by seed). A group with
    both tuning and held-out seeds (``HELD_OUT_FIRST_SEED``) also has each set's figures
    under ``by_seed_set``."""
    done = sorted((r for r in runs if r.complete), key=lambda r: r.seed)
    em = done[0].em if done else None
    out: dict[str, Any] = {
        "seeds": [r.seed for r in done],
        "epochs": [r.epochs_run for r in done],
        "e_m": em,
        "final_eval_success": mean_std([r.rung("kinematic", r.em)["success_rate"]
                                        for r in done]),
        "final_eval_success_standin": mean_std([r.rung("standin", r.em)["success_rate"]
                                                for r in done]),
        "env_steps": mean_std([float(r.summary["env_steps"]) for r in done]),
        "wall_s": mean_std([float(r.summary["wall_s"]) for r in done]),
        "commits": sorted({r.provenance["commit"] for r in done}),
        "dirty_source": any(r.provenance.get("dirty", True) for r in done),
        "unfinished": [r.path.name for r in runs if not r.complete],
        "config": done[0].config if done else None,
        "runs": [{"folder": r.path.name, "seed": r.seed, "epochs": r.epochs_run,
                  "commit": r.provenance["commit"], "machine": run_machine(r),
                  "reused_from": r.provenance.get("reused_from"),
                  "resumes": run_resumes(r),
                  "retries": r.provenance.get("retries", [])} for r in done],
        "machines": sorted({run_machine(r) for r in done}),
    }
    out["reach"] = {}
    for threshold in REACH_THRESHOLDS:
        reached = [(r.seed, hit) for r in done if (hit := first_reach(r, threshold))]
        out["reach"][f"{threshold:g}"] = {
            "seeds": [seed for seed, _ in reached],
            **{key: mean_std([hit[key] for _, hit in reached])
               for key in ("epoch", "env_steps", "wall_s")}}
    out.update(_ladders(done))
    for which in ("kinematic", "standin"):
        out[f"median_pos_err_{which}"] = mean_std(
            [r.rung(which, r.em)["median_pos_err"] for r in done])
        out[f"median_orient_err_{which}"] = mean_std(
            [r.rung(which, r.em)["median_orient_err"] for r in done])
    tuning = [r for r in done if r.seed < HELD_OUT_FIRST_SEED]
    held_out = [r for r in done if r.seed >= HELD_OUT_FIRST_SEED]
    if tuning and held_out:
        out["by_seed_set"] = {"tuning": seed_set_summary(tuning),
                              "held_out": seed_set_summary(held_out)}
    return out


def learning_curves(runs: list[Run], column: str) -> tuple[list[int], list[list[float]]]:
    """Epochs (1-based, as 'after epoch k') where every run has ``column``, and the values."""
    per_run = []
    for r in runs:
        per_run.append({int(row["epoch"]) + 1: float(row[column]) for row in r.metrics
                        if row.get(column) not in (None, "")})
    common = sorted(set.intersection(*(set(d) for d in per_run))) if per_run else []
    return common, [[d[e] for d in per_run] for e in common]


def current_recipe(runs: list[Run]) -> str | None:
    """The recipe ('paper', or a preset's: ``recipes.RECIPE_ROWS``) that every run of a
    paper grid trained with, as the code defines it now; None for a grid of an earlier
    revision of a recipe (``recipes.RECIPE_REVISIONS``), kept as it was recorded."""
    from pccl_agent.research.recipes import RECIPES, recipe_sets

    for recipe in RECIPES:
        if all(tuple(r.provenance["spec"]["sets"]) == recipe_sets(recipe, r.reward)
               for r in runs):
            return recipe
    return None


def run_label(run: Run) -> str:
    """'dense PCCL', 'sparse DDPG': a run's reward and method, as the tables name them."""
    method = "PCCL" if run.provenance["spec"]["curriculum"] == "pccl" else "DDPG"
    return f"{run.reward} {method}"


def run_table(runs: list[Run], reach_threshold: float = REACH_THRESHOLDS[0]) -> str:
    """A markdown table with one row per complete run: kinematic success at each ladder rung
    (the run's own e_m marked), stand-in success at e_m, median final position error at e_m,
    env steps, the first epoch whose evaluation reached ``reach_threshold``, and wall time.
    This is the per-seed table of docs/benchmarks.md, read from the records rather than
    copied by hand."""
    done = [r for r in runs if r.complete]
    if not done:
        raise ValueError("no complete run among the given folders")
    ems = {r.em for r in done}
    if len(ems) != 1:
        raise ValueError(f"the runs have different e_m ({sorted(ems)}); tabulate them apart")
    em = ems.pop()
    rungs = [f"{eps:.2f} (e_m)" if math.isclose(eps, em) else f"{eps:.2f}" for eps in LADDER]
    header = ["run", *rungs, "stand-in at e_m", "median pos err", "env steps",
              f"first >= {reach_threshold:.0%}".replace("%", " %"), "wall"]
    lines = ["| " + " | ".join(header) + " |",
             "|---|" + "---:|" * (len(header) - 1)]
    for r in done:
        hit = first_reach(r, reach_threshold)
        cells = [f"{run_label(r)} s{r.seed}",
                 *(f"{r.rung('kinematic', eps)['success_rate']:.2f}" for eps in LADDER),
                 f"{r.rung('standin', em)['success_rate']:.2f}",
                 f"{r.rung('kinematic', em)['median_pos_err'] * 100:.1f} cm",
                 f"{int(r.summary['env_steps']):,}",
                 f"epoch {hit['epoch']}" if hit else "never",
                 f"{float(r.summary['wall_s']) / 60:.1f} min"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m pccl_agent.research.run_stats", allow_abbrev=False,
        description="Print the per-run table of docs/benchmarks.md (success over the "
                    "precision ladder, stand-in success, median error, env steps, time to "
                    "learn, wall time) for run folders or committed run records.",
        epilog="example: python -m pccl_agent.research.run_stats docs/results/runs/paper/*-s7")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="run folders (runs/experiments/GRID/NAME) or records "
                        "(docs/results/runs/GRID/NAME) of one e_m")
    p.add_argument("--reach", type=float, default=REACH_THRESHOLDS[0],
                   choices=REACH_THRESHOLDS,
                   help="evaluation success that counts as learning, for the 'first >=' "
                        "column (default %(default)s; 0.9 suits the precise recipe)")
    args = p.parse_args(argv)
    runs = []
    for path in args.runs:
        if not (path / "provenance.json").exists() or (run := _load_run(path)) is None:
            p.error(f"{path}: not a run folder of `experiments` or a run record "
                    "(it needs provenance.json and config.yaml)")
        runs.append(run)
    if unfinished := [str(r.path) for r in runs if not r.complete]:
        print("not finished (left out): " + ", ".join(unfinished), file=sys.stderr)
    try:
        print(run_table(runs, args.reach))
    except ValueError as exc:
        p.error(str(exc))
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
