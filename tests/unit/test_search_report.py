"""The report's recipe searches: each search's trials as a table, best first and marked."""

from __future__ import annotations

import json
from pathlib import Path

from pccl_agent.research.search_report import searches_section, trials_table

SEARCH = {
    "name": "lr", "space_file": "lr.yaml",
    "space": {"ddpg.actor_lr": {"loguniform": [1e-4, 1e-3]},
              "ddpg.batch_size": {"choice": [64, 128]}},
    "base": {"preset": "precise", "reward": "dense", "curriculum": "pccl", "epochs": 600,
             "eval_every": 20, "seed": 0, "sets": []},
    "asha": {"grace_period": 100, "reduction_factor": 3.0}, "metric": "eval_success",
    "trials": [
        {"id": 1, "config": {"ddpg.actor_lr": 0.000312, "ddpg.batch_size": 128},
         "last": 0.8, "best": 0.85, "epochs": 600, "ended": "full length", "error": None},
        {"id": 0, "config": {"ddpg.actor_lr": 0.0009, "ddpg.batch_size": 64},
         "last": 0.1, "best": 0.1, "epochs": 100, "ended": "stopped by ASHA", "error": None},
        {"id": 2, "config": {"ddpg.actor_lr": 0.0001, "ddpg.batch_size": 64},
         "last": None, "best": None, "epochs": 0, "ended": "error", "error": "boom"}],
    "best": 1, "cluster": "a local Ray with 2 CPUs", "wall_s": 1234.5,
    "command": "python -m pccl_agent.research.experiments tune --space lr.yaml"}


def test_the_trials_table_has_a_column_per_field_and_marks_the_best() -> None:
    lines = trials_table(SEARCH)
    assert lines[0] == ("| trial | `ddpg.actor_lr` | `ddpg.batch_size` | last eval success "
                        "| best | epochs | ended |")
    assert lines[2] == "| 1 **best** | 0.000312 | 128 | 0.80 | 0.85 | 600 | full length |"
    assert lines[3] == "| 0 | 0.0009 | 64 | 0.10 | 0.10 | 100 | stopped by ASHA |"
    assert lines[4] == "| 2 | 0.0001 | 64 | - | - | 0 | error |"


def test_the_section_lists_every_search_found_and_none_without(tmp_path: Path) -> None:
    assert searches_section(tmp_path) == []
    for name in ("lr", "tau"):
        folder = tmp_path / "searches" / name
        folder.mkdir(parents=True)
        (folder / "trials.json").write_text(json.dumps({**SEARCH, "name": name}))
    text = "\n".join(searches_section(tmp_path))
    assert text.startswith("## Recipe searches")
    assert text.index("### Search `lr`") < text.index("### Search `tau`")
    assert "3 trials of `--preset precise` (dense reward, curriculum pccl, 600 epochs" in text
    assert "grace 100 epochs, reduction factor 3); 1234 s on a local Ray with 2 CPUs" in text
    assert "[`searches/lr/best.yaml`](searches/lr/best.yaml)" in text
    assert f"Made by: `{SEARCH['command']}`" in text


def test_a_search_without_a_finished_trial_says_no_preset(tmp_path: Path) -> None:
    folder = tmp_path / "searches" / "none"
    folder.mkdir(parents=True)
    (folder / "trials.json").write_text(json.dumps({**SEARCH, "best": None}))
    text = "\n".join(searches_section(tmp_path))
    assert "no preset was written" in text and "best.yaml" not in text
