"""``report``: the results report of the experiment runs: Fig. 3, Tables II and III, ladders.

Reads the run folders ``experiments`` wrote (``<root>/<grid>/<run>/``: provenance.json,
config.yaml, metrics.csv, summary.json, eval_kinematic.json, eval_real_standin.json) and
writes ``<out>/README.md``, one Fig. 3 PNG per paper grid and ``<out>/summary.json``.
A run with no folder there is read from its committed record (``run_records``,
``<records>/<grid>/<run>/``, the same files with metrics.csv gzipped), so a fresh clone
rebuilds the report the repository shows. Only what the runs measured goes in: a run
without its final evaluations is listed as unfinished and left out of the tables.

Usage: python -m pccl_agent.research.report [--root runs/experiments] [--records docs/results/runs]
                                   [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from pccl_agent.config import preset_epochs
from pccl_agent.research import prose
from pccl_agent.research.figures import figure_command, plot_fig3
from pccl_agent.research.grids import METHOD_LABEL, grid_recipe, parse_paper_grid_name
from pccl_agent.research.recipes import ABLATIONS, RECIPE_ROWS
from pccl_agent.research.run_records import DEFAULT_RECORDS
from pccl_agent.research.run_stats import (
    HELD_OUT_FIRST_SEED,
    LADDER,
    REACH_THRESHOLDS,
    Run,
    cell_summary,
    current_recipe,
    load_runs,
)
from pccl_agent.research.search_report import searches_section
from pccl_agent.research.statistics import (
    cells_em,
    empty_replay_runs,
    paired_seeds,
    seed_tally,
)
from pccl_agent.training.machine import machine_facts
from pccl_msgs_py.exit_codes import EXIT_OK, EXIT_USAGE

PAPER_TABLE_II_S = {("dense", "ddpg"): 22 * 3600 + 29 * 60 + 6, ("sparse", "ddpg"): 52.5 * 3600,
                    ("dense", "pccl"): 18 * 3600 + 1 * 60 + 33,
                    ("sparse", "pccl"): 19 * 3600 + 41 * 60 + 20}
"""Table II of the paper: total training time (Gazebo, their machine)."""
PAPER_TABLE_III = {("dense", "ddpg"): (0.950, 0.950), ("sparse", "ddpg"): (0.000, 0.000),
                   ("dense", "pccl"): (0.982, 0.980), ("sparse", "pccl"): (0.715, 0.705)}
"""Table III of the paper: success (sim, real) of the final policies."""


# -- formatting ----------------------------------------------------------------------------
def fmt_ms(stats: dict[str, Any], digits: int = 3) -> str:
    """A mean ± sample SD over seeds (the mean alone for one seed, '-' for none) for a
    table cell."""
    if stats["mean"] is None:
        return "-"
    if len(stats["per_seed"]) == 1:
        return f"{stats['mean']:.{digits}f}"
    return f"{stats['mean']:.{digits}f} ± {stats['std']:.{digits}f}"


def fmt_count(stats: dict[str, Any]) -> str:
    """A mean ± std of counts (env steps), with thousands separators."""
    if stats["mean"] is None:
        return "-"
    if len(stats["per_seed"]) == 1:
        return f"{stats['mean']:,.0f}"
    return f"{stats['mean']:,.0f} ± {stats['std']:,.0f}"


def fmt_duration(seconds: float) -> str:
    """Seconds as '1h02m03s', so hours-long trainings compare at a glance with the paper's."""
    seconds = round(seconds)
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m{seconds % 60:02d}s"


def describe_resumes(resumes: list[dict[str, Any]] | None) -> str:
    """One table cell: "unbroken", or each resume's epoch, replay and commit. An entry added
    to an older record by hand says where it comes from (``reconstructed_from``), and may
    not know the epoch exactly."""
    if resumes is None:
        return "*not recorded*"
    if not resumes:
        return "unbroken"
    return "; ".join(
        (f"at epoch {r['epoch']}, " if r.get("epoch") is not None else "")
        + ("replay restored" if r.get("replay_restored") else "**empty replay**")
        + (f", {r['commit'][:10]}" if r.get("commit") else "")
        + (f" ({r['reconstructed_from']})" if r.get("reconstructed_from") else "")
        for r in resumes)


# -- markdown ------------------------------------------------------------------------------
def _paper_grid_section(name: str, runs: list[Run], out: Path) -> tuple[list[str], dict]:
    """A paper grid's section (Fig. 3, Tables II and III, ladders, runs) and its summary.

    Args:
        name: The grid's folder name.
        runs: The grid's runs, finished or not.
        out: The report's folder, where the grid's Fig. 3 is drawn.

    Returns:
        The section's markdown lines, and the grid's entry of summary.json.
    """
    by_cell: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        reward, method = r.group.split("/")
        by_cell.setdefault((reward, method), []).append(r)
    epochs = max(int(r.config["train"]["epochs"]) for r in runs)
    seeds = sorted({r.seed for r in runs})
    fig = out / f"fig3-{name}.png"
    plot_fig3(by_cell, fig, f"{name}: {epochs} epochs, seeds {seeds}")
    cells = {f"{reward}/{method}": cell_summary(rs) for (reward, method), rs in
             sorted(by_cell.items())}
    shortened = epochs < 3000
    lines = [f"## Grid `{name}`", "", prose.paragraph("spread"), ""]
    recipe = {r.reward: r.provenance["spec"]["sets"] for r in runs}
    if any(recipe.values()):
        lines += [prose.paragraph("not_paper_recipe", recipes="; ".join(
            f"{reward}: {', '.join(sets) or '(paper recipe)'}"
            for reward, sets in sorted(recipe.items()))), ""]
    recipe, earlier = grid_recipe(name)
    if earlier:
        lines += [prose.paragraph("earlier_revision", recipe=recipe), ""]
    elif recipe not in (None, "paper") and current_recipe(runs) == recipe:
        lines += [f"These are the settings `train --preset {recipe}` trains with"
                  + ("" if epochs == preset_epochs(recipe) else
                     f", run for {epochs} epochs instead of its {preset_epochs(recipe)}")
                  + ".", ""]
    if shortened:
        lines += [prose.paragraph("shortened", epochs=epochs,
                                  dense_decay=round(1000 * epochs / 3000),
                                  sparse_decay=round(2500 * epochs / 3000)), ""]
    lines += [f"![Fig. 3, {name}]({fig.name})", "",
              "### Table II: total training wall time", "",
              "| method | dense (here) | sparse (here) | dense (paper) | sparse (paper) |",
              "|---|---|---|---|---|"]
    for method in ("ddpg", "pccl"):
        here = []
        for reward in ("dense", "sparse"):
            c = cells.get(f"{reward}/{method}")
            here.append("-" if not c or c["wall_s"]["mean"] is None else
                        f"{fmt_duration(c['wall_s']['mean'])} (n={len(c['seeds'])})")
        paper = [fmt_duration(PAPER_TABLE_II_S[(r, method)]) for r in ("dense", "sparse")]
        lines.append(f"| {METHOD_LABEL[method]} | {here[0]} | {here[1]} | {paper[0]} | "
                     f"{paper[1]} |")
    lines += ["", prose.paragraph("table_ii_load"), ""]
    machines = sorted({m for c in cells.values() for m in c["machines"]} - {"not recorded"})
    if len(machines) > 1:
        lines += [prose.paragraph("machines", count=len(machines),
                                  machines="; ".join(machines)), ""]
    lines += reach_table(cells)
    lines += ["### Table III: success of the final policies at e_m (100 fresh goals)", "",
              "| method | dense sim | dense stand-in | sparse sim | sparse stand-in | "
              "paper dense sim / real | paper sparse sim / real |",
              "|---|---|---|---|---|---|---|"]
    for method in ("ddpg", "pccl"):
        row = [METHOD_LABEL[method]]
        for reward in ("dense", "sparse"):
            c = cells.get(f"{reward}/{method}")
            row += ["-", "-"] if not c else [fmt_ms(c["final_eval_success"], 2),
                                             fmt_ms(c["final_eval_success_standin"], 2)]
        for reward in ("dense", "sparse"):
            sim, real = PAPER_TABLE_III[(reward, method)]
            row.append(f"{sim:.3f} / {real:.3f}")
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", prose.paragraph("table_iii_standin"), ""]
    lines += per_seed_table(cells)
    lines += ladder_table(cells, "Precision ladder (kinematic arm)", "kinematic")
    lines += ladder_table(cells, "Precision ladder (stand-in arm)", "standin")
    unfinished = [n for c in cells.values() for n in c["unfinished"]]
    if unfinished:
        lines += [f"Unfinished runs (not in the tables): {', '.join(unfinished)}", ""]
    lines += runs_table(cells)
    return lines, {"kind": "paper", "epochs": epochs, "shortened": shortened,
                   "recipe": recipe, "earlier_revision": earlier, "cells": cells}


def per_seed_table(cells: dict[str, dict]) -> list[str]:
    """Kinematic success at e_m per seed and reward, DDPG beside PCCL: the spread behind the
    means, and whether PCCL's lead holds seed by seed."""
    lines: list[str] = []
    for reward in ("dense", "sparse"):
        ddpg, pccl = cells.get(f"{reward}/ddpg"), cells.get(f"{reward}/pccl")
        if not ddpg or not pccl or not (pairs := paired_seeds(ddpg, pccl)):
            continue
        lines += [f"| {reward}, seed | " + " | ".join(str(seed) for seed, _, _ in pairs) + " |",
                  "|---|" + "---:|" * len(pairs),
                  "| DDPG | " + " | ".join(f"{d:.2f}" for _, d, _ in pairs) + " |",
                  "| PCCL | " + " | ".join(f"{p:.2f}" for _, _, p in pairs) + " |",
                  "| PCCL - DDPG | " + " | ".join(f"{p - d:+.2f}" for _, d, p in pairs)
                  + " |", "",
                  f"{reward}: PCCL {seed_tally(pairs)}.", ""]
    if lines:
        lines = ["### Per seed: success of the final policies at e_m (kinematic arm)", "",
                 *lines]
    return lines


def headline(name: str, cells: dict[str, dict], earlier_revision: bool = False
             ) -> list[str]:
    """One line per reward of a paper grid: PCCL against the baseline at e_m, and the env
    steps each used (the load-free measure of cost), computed from the cells. A grid of an
    earlier revision of its recipe gets one line saying so: the short version is about what
    the code trains now."""
    if earlier_revision:
        return [f"- `{name}`: an earlier revision of its recipe, kept as it was recorded "
                "(its section below)."]
    out = []
    for reward in ("dense", "sparse"):
        ddpg, pccl = cells.get(f"{reward}/ddpg"), cells.get(f"{reward}/pccl")
        if not ddpg or not pccl or not ddpg["seeds"] or not pccl["seeds"]:
            continue
        steps = 1.0 - pccl["env_steps"]["mean"] / ddpg["env_steps"]["mean"]
        out.append(f"- `{name}`, {reward}: PCCL {fmt_ms(pccl['final_eval_success'], 2)} "
                   f"(n={len(pccl['seeds'])}) against DDPG at fixed e_m "
                   f"{fmt_ms(ddpg['final_eval_success'], 2)} (n={len(ddpg['seeds'])}) "
                   f"success at e_m = {pccl['e_m']:g}; PCCL used {abs(steps):.0%} "
                   f"{'fewer' if steps >= 0 else 'more'} env steps "
                   f"({pccl['env_steps']['mean']:,.0f} against {ddpg['env_steps']['mean']:,.0f})")
        pairs = paired_seeds(ddpg, pccl)
        out[-1] += f"; PCCL {seed_tally(pairs)}." if len(pairs) > 1 else "."
        broken = empty_replay_runs(pccl) + empty_replay_runs(ddpg)
        if broken:
            out[-1] += (f" Resumed from an empty replay buffer, so not the unbroken run of "
                        f"its seed: {', '.join(broken)} (runs table).")
    return out


PAPER_CLAIMS = {"dense": 0.98, "sparse": 0.715}
"""What the paper's Table III has PCCL reach in simulation (0.982 dense, 0.715 sparse): the
targets a paper grid's PCCL cells are checked against, dense also in fewer env steps than
the fixed-e_m baseline (the paper's claim is speed)."""


def paper_claims(name: str, cells: dict[str, dict]) -> list[str]:
    """One line for a paper grid: are the paper's claims for PCCL met by its cells (success
    at the grid's e_m against ``PAPER_CLAIMS``, dense env steps against the baseline)?"""
    parts = []
    for reward, target in PAPER_CLAIMS.items():
        ddpg, pccl = cells.get(f"{reward}/ddpg"), cells.get(f"{reward}/pccl")
        if not ddpg or not pccl or not ddpg["seeds"] or not pccl["seeds"]:
            continue
        success = pccl["final_eval_success"]["mean"]
        reached = success >= target - 1e-9  # counts over 100 goals, compared as such
        claim = f"{reward} PCCL {success:.2f} against >= {target:g}"
        if reward == "dense":
            fewer = pccl["env_steps"]["mean"] < ddpg["env_steps"]["mean"]
            claim += (f", in {'fewer' if fewer else 'more'} env steps than the baseline: "
                      f"**{'met' if reached and fewer else 'not met'}**")
        else:
            claim += (f": **{'met' if reached else 'not met'}** (the baseline "
                      f"{ddpg['final_eval_success']['mean']:.2f}; the paper's 0.00)")
        parts.append(claim)
    if not parts:
        return []
    return [f"- `{name}` against the paper's claims, at e_m = {cells_em(cells):g}: "
            + "; ".join(parts) + "."]


def reach_table(cells: dict[str, dict]) -> list[str]:
    """Epochs, env steps and wall time until the first evaluation at or above each of
    ``REACH_THRESHOLDS``, per method and reward, over the seeds that got there."""
    lines = ["### Time to learn: the first evaluation at or above a success rate at e_m", "",
             "| reward | method | success | seeds that got there | epoch | env steps | "
             "wall time |", "|---|---|---|---|---|---|---|"]
    for reward in ("dense", "sparse"):
        for threshold in REACH_THRESHOLDS:
            for method in ("ddpg", "pccl"):
                c = cells.get(f"{reward}/{method}")
                if not c or not c["seeds"]:
                    continue
                reach = c["reach"][f"{threshold:g}"]
                head = (f"| {reward} | {METHOD_LABEL[method]} | >= {threshold:g} | "
                        f"{len(reach['seeds'])} of {len(c['seeds'])} |")
                if not reach["seeds"]:
                    lines.append(f"{head} - | - | - |")
                    continue
                wall = reach["wall_s"]
                wall_text = fmt_duration(wall["mean"]) + (
                    f" ± {fmt_duration(wall['std'])}" if len(wall["per_seed"]) > 1 else "")
                lines.append(f"{head} {fmt_ms(reach['epoch'], 0)} | "
                             f"{fmt_count(reach['env_steps'])} | {wall_text} |")
    return [*lines, "", prose.paragraph("reach_note"), ""]


def runs_table(cells: dict[str, dict]) -> list[str]:
    """Every run behind a table: folder, seed, epochs, the commit that started it, and its
    resumes (the resolved config of each is its config.yaml, and the first of each group is
    in summary.json)."""
    lines = ["<details><summary>Runs behind these numbers</summary>", "",
             "| group | run folder | seed | epochs | commit | trained on | resumed |",
             "|---|---|---|---|---|---|---|"]
    for name, c in cells.items():
        for r in c["runs"]:
            copied = f" (copy of {r['reused_from']})" if r.get("reused_from") else ""
            retried = f"; retried after {len(r['retries'])} lost attempt(s)" \
                if r.get("retries") else ""
            lines.append(f"| {name} | {r['folder']}{copied} | {r['seed']} | {r['epochs']} | "
                         f"{r['commit'][:10]} | {r['machine']} | "
                         f"{describe_resumes(r.get('resumes'))}{retried} |")
    return [*lines, "", prose.paragraph("runs_note"), "", "</details>", ""]


def ladder_table(cells: dict[str, dict], title: str, which: str) -> list[str]:
    """Success at every precision of the ladder per group, on the ``which`` arm
    ('kinematic' or 'standin'): how precise each policy is, not only whether it meets e_m."""
    head = " | ".join(f"{e:g}" for e in LADDER)
    lines = [f"### {title}", "", prose.paragraph("ladder_intro"), "",
             f"| run group | seeds | {head} | median pos err m | median orient err rad |",
             "|---|---|" + "---|" * len(LADDER) + "---|---|"]
    for name, c in cells.items():
        rungs = " | ".join(fmt_ms(c[f"ladder_{which}"][f"{e:g}"], 2) for e in LADDER)
        lines.append(f"| {name} | {len(c['seeds'])} | {rungs} | "
                     f"{fmt_ms(c[f'median_pos_err_{which}'], 3)} | "
                     f"{fmt_ms(c[f'median_orient_err_{which}'], 3)} |")
    return [*lines, ""]


PRECISION_TARGETS = {"dense": 0.99, "sparse": 0.95}
"""Success at 2 cm / 0.02 rad asked of the best recipe per reward (the precise-reaching
target), within the paper's 3000 epochs and 30 minutes of training here."""
TARGET_RUNG = "0.02"
TARGET_WALL_S = 30 * 60


def _precision_targets(cells: dict[str, dict], rewards: dict[str, str]) -> list[str]:
    """One line per reward: the row with the best mean success at 2 cm (at least two
    seeds, so one lucky seed is not the best row), against the target."""
    out = []
    for reward, target in PRECISION_TARGETS.items():
        rows = [(c["ladder_kinematic"][TARGET_RUNG]["mean"], g) for g, c in cells.items()
                if rewards[g] == reward and len(c["seeds"]) >= 2]
        if not rows:
            continue
        best, group = max(rows)
        cell = cells[group]
        wall = cell["wall_s"]["mean"]
        epochs = max(cell["epochs"])
        # Success rates are counts over 100 goals: compare them as such, not as floats
        # (the mean of 0.99, 0.98 and 1.00 is 0.98999... in binary).
        met = best >= target - 1e-9 and wall < TARGET_WALL_S and epochs <= 3000
        out.append(f"- {reward}: target >= {target:.2f} at {TARGET_RUNG} in <= 3000 epochs and "
                   f"< 30 min of training; best row over >= 2 seeds `{group}`: "
                   f"{fmt_ms(cell['ladder_kinematic'][TARGET_RUNG], 2)} "
                   f"(n={len(cell['seeds'])}), {epochs} epochs, {fmt_duration(wall)} mean "
                   f"training wall time: **{'met' if met else 'not met'}**.")
    return ["Precision targets (computed from the rows above):", "", *out, ""] if out else []


def _seed_set_table(cells: dict[str, dict]) -> list[str]:
    """Rows trained on held-out seeds too: tuning and held-out figures side by side, both
    arms ('' when no row has held-out seeds)."""
    split = {g: c["by_seed_set"] for g, c in cells.items() if "by_seed_set" in c}
    if not split:
        return []
    head = " | ".join(f"{e:g}" for e in LADDER)
    lines = [f"Tuning seeds (0-{HELD_OUT_FIRST_SEED - 1}) and held-out seeds (from "
             f"{HELD_OUT_FIRST_SEED}, trained after the row was fixed), success by precision:",
             "", f"| row | seeds | kinematic {head} | stand-in {head} | wall time |",
             "|---|---|" + "---|" * (2 * len(LADDER)) + "---|"]
    for g, sets in split.items():
        for label, c in (("tuning", sets["tuning"]), ("held-out", sets["held_out"])):
            rungs = " | ".join(fmt_ms(c[f"ladder_{which}"][f"{e:g}"], 3)
                               for which in ("kinematic", "standin") for e in LADDER)
            lines.append(f"| {g} | {label}: {len(c['seeds'])} ({min(c['seeds'])}-"
                         f"{max(c['seeds'])}) | {rungs} | {fmt_duration(c['wall_s']['mean'])} |")
    return [*lines, ""]


def _ablation_section(name: str, runs: list[Run]) -> tuple[list[str], dict]:
    """An ablation grid's section (one row per changed config, the precision targets) and
    its summary.json entry, rows in the runner's order so tables line up across grids."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.group, []).append(r)
    order = list(ABLATIONS)  # the runner's row order; unknown rows last, by name
    groups = dict(sorted(groups.items(), key=lambda kv: (
        order.index(kv[0]) if kv[0] in order else len(order), kv[0])))
    cells = {g: cell_summary(rs) for g, rs in groups.items()}
    epochs = max(int(r.config["train"]["epochs"]) for r in runs)
    head = " | ".join(f"{e:g}" for e in LADDER)
    lines = [f"## Ablations `{name}` ({epochs} epochs, same seeds and goals for every row)", "",
             f"| row | reward | changes | seeds | {head} | median pos err m | wall time | "
             "env steps |", "|---|---|---|---|" + "---|" * len(LADDER) + "---|---|---|"]
    for g, c in cells.items():
        if not c["seeds"]:
            lines.append(f"| {g} | | unfinished | 0 |" + " |" * (len(LADDER) + 3))
            continue
        spec = groups[g][0].provenance["spec"]
        sets = list(spec["sets"])
        if spec["curriculum"] != "pccl":
            sets.insert(0, f"--curriculum {spec['curriculum']}")
        rungs = " | ".join(fmt_ms(c["ladder_kinematic"][f"{e:g}"], 2) for e in LADDER)
        lines.append(f"| {g} | {groups[g][0].reward} | {', '.join(sets) or '(paper recipe)'} "
                     f"| {len(c['seeds'])} | {rungs} | "
                     f"{fmt_ms(c['median_pos_err_kinematic'], 3)} | "
                     f"{fmt_duration(c['wall_s']['mean'])} | {c['env_steps']['mean']:,.0f} |")
    lines += ["", prose.paragraph("ablation_load"), ""]
    lines += _seed_set_table(cells)
    lines += _precision_targets(cells, {g: groups[g][0].reward for g in cells})
    presets = [f"`train --preset {preset}` is the row `{row}` for {reward} reward at "
               f"{preset_epochs(preset)} epochs"
               for preset, rows in RECIPE_ROWS.items() for reward, row in rows.items()
               if cells.get(row, {}).get("seeds") and epochs == preset_epochs(preset)]
    if presets:
        lines += ["; ".join(presets) + ".", ""]
    lines += runs_table(cells)
    return lines, {"kind": "ablations", "epochs": epochs, "cells": cells}


def _grid_order(path: Path) -> tuple[int, int, int, str]:
    """Paper grids first, the longest first (the full one before shortened ones), a recipe's
    latest revision before its earlier ones, then the ablations."""
    parsed = parse_paper_grid_name(path.name)
    if parsed is None:
        return (1, 0, 0, path.name)
    _, revision, epochs = parsed
    return (0, -epochs, -revision, path.name)


def _report_command(root: Path, records: Path | None, out: Path) -> str:
    """The command that rebuilds this report, so the report says how it was made."""
    where = f" --records {records}" if records is not None else " --records ''"
    return f"python -m pccl_agent.research.report --root {root}{where} --out {out}"


def write_report(root: Path, out: Path, records: Path | None = None) -> Path:
    """Write ``out/README.md``, the figures and ``out/summary.json`` from the run folders
    under ``root`` and, for runs without one, their records under ``records``; return the
    README."""
    out.mkdir(parents=True, exist_ok=True)
    names = {p.name for base in (root, records) if base is not None and base.is_dir()
             for p in base.iterdir() if p.is_dir() and not p.name.startswith(".")}
    grids = sorted((root / name for name in names), key=_grid_order)
    machine = machine_facts()
    from_records = "" if records is None else \
        " " + prose.paragraph("from_records", records=records)
    others = ", ".join(f"{k} {v}" for k, v in machine.items()
                       if k not in ("cpu", "cores", "python"))
    lines = ["# Results: reproducing PCCL (Fig. 3, Tables II and III) and going beyond", "",
             prose.paragraph("generated",
                             generated=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                             command=_report_command(root, records, out),
                             from_records=from_records), "",
             prose.paragraph("machine", cpu=machine["cpu"], cores=machine["cores"],
                             python=machine["python"], others=others), ""]
    if records is not None:
        lines += [prose.paragraph("recorded_policies", records=records), ""]
    summary: dict[str, Any] = {"generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                               time.gmtime()),
                               "machine": machine, "ladder": list(LADDER), "grids": {}}
    sections: list[str] = []
    headlines: list[str] = []
    for grid in grids:
        runs = load_runs(grid, records / grid.name if records is not None else None)
        if not runs:
            continue
        if grid.name.startswith("paper"):
            section, data = _paper_grid_section(grid.name, runs, out)
            earlier = data["earlier_revision"]
            headlines += headline(grid.name, data["cells"], earlier_revision=earlier)
            if not earlier:
                headlines += paper_claims(grid.name, data["cells"])
        else:
            section, data = _ablation_section(grid.name, runs)
        sections += section
        summary["grids"][grid.name] = data
    if headlines:
        lines += ["## In short", "", *headlines, "", prose.paragraph("in_short"), ""]
    lines += sections
    lines += searches_section(out)  # experiments tune's trials tables
    # fig1.png first, then the others (e.g. fig1-precise.png) by name.
    figures = sorted(out.glob("fig1*.png"), key=lambda f: (f.name != "fig1.png", f.name))
    if figures:
        lines += ["## Fig. 1: a trained policy reaching a goal", ""]
        for figure in figures:
            lines += [f"![Fig. 1]({figure.name})", ""]
            if command := figure_command(figure):
                lines += [f"`{figure.name}`: `{command}`", ""]
        lines += [prose.paragraph("fig1_made_by", out=out), ""]
    if not summary["grids"]:
        lines += [prose.paragraph("no_runs", root=root), ""]
    snapshots = sorted((d for d in out.iterdir() if (d / "README.md").exists()), reverse=True)
    if snapshots:
        lines += ["## Earlier reports", "", prose.paragraph("earlier_reports"), "",
                  *(f"- [`{d.name}/`]({d.name}/README.md)" for d in snapshots), ""]
    lines += [*prose.block("differences"), "",
              *prose.block("regenerate", report_command=_report_command(root, records, out)),
              ""]
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    readme = out / "README.md"
    readme.write_text("\n".join(lines))
    return readme


def main(argv: list[str] | None = None) -> int:
    """Write the report from the arguments' run folders and records.

    Args:
        argv: The arguments; None for the process's own.

    Returns:
        The exit status: 0 when written, 2 with neither run folders nor records.
    """
    p = argparse.ArgumentParser(prog="report", description=__doc__, allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", default="runs/experiments", help="the experiments' run folders")
    p.add_argument("--records", default=str(DEFAULT_RECORDS), metavar="DIR",
                   help="committed run records, read for runs with no folder under --root "
                        "('' for none; default %(default)s)")
    p.add_argument("--out", default="docs/results", help="where the report goes")
    args = p.parse_args(argv)
    root, records = Path(args.root), Path(args.records) if args.records else None
    if not root.is_dir() and (records is None or not records.is_dir()):
        print(f"report: no run folder '{root}' and no records"
              + (f" in '{records}'" if records is not None else "")
              + " (run the experiments first)", file=sys.stderr)
        return EXIT_USAGE
    print(f"wrote {write_report(root, Path(args.out), records)}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
