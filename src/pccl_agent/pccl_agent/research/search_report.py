"""The report's recipe searches: one table of trials per ``experiments tune`` search.

A search writes ``<report>/searches/<name>/trials.json`` (``tune.write_search``); the report
reads every such file, so ``make report`` keeps the searches it finds beside the grids.
Plain data in, markdown out: no Ray here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

SEARCHES = "searches"
"""The report's sub-folder of searches: ``<report>/searches/<name>/``."""


def _value(value: Any) -> str:
    """A config value short enough for a table cell."""
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def trials_table(search: dict[str, Any]) -> list[str]:
    """A search's trials, best first: the values it tried, the last and best evaluation
    success, the epochs trained and whether ASHA stopped the trial early."""
    keys = list(search["space"])
    lines = ["| trial | " + " | ".join(f"`{k}`" for k in keys) +
             " | last eval success | best | epochs | ended |",
             "|---|" + "---|" * len(keys) + "---|---|---|---|"]
    for t in search["trials"]:
        cells = " | ".join(_value(t["config"].get(k)) for k in keys)
        last = "-" if t["last"] is None else f"{t['last']:.2f}"
        best = "-" if t["best"] is None else f"{t['best']:.2f}"
        star = " **best**" if t["id"] == search.get("best") else ""
        lines.append(f"| {t['id']}{star} | {cells} | {last} | {best} | {t['epochs']} | "
                     f"{t['ended']} |")
    return lines


def search_section(search: dict[str, Any], folder: str) -> list[str]:
    """One search: what it searched and how, its trials, and the preset it wrote."""
    b = search["base"]
    lines = [f"### Search `{search['name']}`", "",
             f"{len(search['trials'])} trials of `--preset {b['preset']}` ({b['reward']} "
             f"reward, curriculum {b['curriculum']}, {b['epochs']} epochs, evaluation every "
             f"{b['eval_every']}), Optuna's sampler over `{search['space_file']}`, ASHA "
             f"stopping on `eval_success` (grace {search['asha']['grace_period']} epochs, "
             f"reduction factor {search['asha']['reduction_factor']:g}); "
             f"{search['wall_s']:.0f} s on {search['cluster']}.", "",
             *trials_table(search), ""]
    if search.get("best") is not None:
        lines += [f"Best: trial {search['best']}, written as the preset "
                  f"[`{folder}/best.yaml`]({folder}/best.yaml): "
                  f"`train --config {folder}/best.yaml`.", ""]
    else:
        lines += ["No trial reported an evaluation: no preset was written.", ""]
    return [*lines, f"Made by: `{search['command']}`", ""]


def searches_section(out: Path) -> list[str]:
    """The report's searches section, from ``out/searches/*/trials.json``; none without
    searches."""
    found = sorted((out / SEARCHES).glob("*/trials.json"))
    if not found:
        return []
    lines = ["## Recipe searches", ""]
    for path in found:
        lines += search_section(json.loads(path.read_text()),
                                f"{SEARCHES}/{path.parent.name}")
    return lines
