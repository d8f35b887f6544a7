"""``experiments tune`` on the tests' Ray head: a 4-trial search with ASHA, its preset and
its trials table, and the one-line refusals of bad input.

The trials are real ``train`` processes, shrunk (4 epochs of 4 updates, 2 evaluation goals)
so that the search itself, not the learning, is what is tested.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pccl_agent.research import experiments, report
from pccl_agent.research.tune import eval_rows, load_space, set_items

SPACE = "ddpg.actor_lr: {loguniform: [1e-4, 1e-3]}\nddpg.batch_size: {choice: [64, 128]}\n"


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_four_trial_search_writes_its_preset_and_trials_table(
        ray_head: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    space = tmp_path / "lr.yaml"
    space.write_text(SPACE)
    out = tmp_path / "report"
    status = experiments.main([
        "tune", "--space", str(space), "--trials", "4", "--epochs", "4", "--eval-every", "1",
        "--grace", "1", "--reduction-factor", "2", "--set", "train.eval_goals=2",
        "--set", "ddpg.updates_per_epoch=4", "--address", ray_head,
        "--root", str(tmp_path / "tune"), "--report", str(out),
        "--grids", str(tmp_path / "no-grids"), "--records", ""])
    printed = capsys.readouterr()
    assert status == 0, printed.err[-2000:]
    search = json.loads((out / "searches" / "lr" / "trials.json").read_text())
    trials = search["trials"]
    assert len(trials) == 4 and search["asha"] == {"grace_period": 1, "reduction_factor": 2}
    for t in trials:
        assert t["error"] is None
        assert 1e-4 <= t["config"]["ddpg.actor_lr"] <= 1e-3
        assert t["config"]["ddpg.batch_size"] in (64, 128)
        # every evaluation the trainer wrote reached Tune: one per epoch trained
        assert t["ended"] in ("full length", "stopped by ASHA")
        assert 1 <= t["epochs"] <= 4 and (t["epochs"] == 4) == (t["ended"] == "full length")
        assert 0.0 <= t["best"] <= 1.0
    full = [t for t in trials if t["ended"] == "full length"]
    best = next(t for t in trials if t["id"] == search["best"])
    assert best in full and best["last"] == max(t["last"] for t in full)
    # the preset is the best trial's whole config, and train takes it as it is
    preset = out / "searches" / "lr" / "best.yaml"
    assert preset.read_text() == (tmp_path / "tune" / "lr" / "best.yaml").read_text()
    printed_config = subprocess.run(
        [sys.executable, "-m", "pccl_agent.apps.train", "--config", str(preset),
         "--print-config"], capture_output=True, text=True, timeout=60, check=True).stdout
    resolved = yaml.safe_load(printed_config)
    assert resolved["ddpg"]["actor_lr"] == pytest.approx(best["config"]["ddpg.actor_lr"])
    assert resolved["ddpg"]["batch_size"] == best["config"]["ddpg.batch_size"]
    assert resolved["ddpg"]["updates_per_epoch"] == 4 and resolved["train"]["epochs"] == 4
    # no trial's seed or folder: train picks its own default folder
    assert resolved["train"]["seed"] == 0 and "pccl-trial-" not in resolved["train"]["run_dir"]
    # the report shows the trials
    text = (out / "README.md").read_text()
    assert "### Search `lr`" in text and "| trial | `ddpg.actor_lr` | `ddpg.batch_size` |" in text
    assert text.count(" | full length |") + text.count(" | stopped by ASHA |") == 4
    assert "searches/lr/best.yaml" in text
    # and keeps them when rebuilt without the search
    report.write_report(tmp_path / "no-grids", out)
    assert "### Search `lr`" in (out / "README.md").read_text()


@pytest.mark.parametrize(("space", "message"), [
    ("ddpg.nope: {uniform: [0, 1]}", "'ddpg.nope' is not a config field"),
    ("ddpg.tau: {gaussian: [0, 1]}", "unknown distribution 'gaussian'"),
    ("ddpg.tau: {uniform: [0.1, 0.01]}", "uniform needs low < high"),
    ("ddpg.actor_lr: {loguniform: [0, 1]}", "and low > 0"),
    ("ddpg.tau: {uniform: [a, b]}", "bounds must be numbers"),
    ("- just a list", "expected a mapping of SECTION.FIELD"),
])
def test_a_bad_space_is_refused_in_one_line(space: str, message: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "space.yaml"
    path.write_text(space)
    assert experiments.main(["tune", "--space", str(path), "--root", str(tmp_path / "t"),
                             "--report", ""]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_a_missing_space_and_a_bad_address_are_usage_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert experiments.main(["tune", "--space", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read the search space" in capsys.readouterr().err
    (tmp_path / "s.yaml").write_text(SPACE)
    assert experiments.main(["tune", "--space", str(tmp_path / "s.yaml"), "--address",
                             "head"]) == 2
    assert "--address must be HOST:PORT" in capsys.readouterr().err


def test_the_space_reads_yaml_numbers_and_trial_values_become_set_items(
        tmp_path: Path) -> None:
    path = tmp_path / "space.yaml"
    path.write_text(SPACE + "replay.her_k: {randint: [2, 9]}\n")
    assert load_space(path) == {"ddpg.actor_lr": ("loguniform", [1e-4, 1e-3]),
                                "ddpg.batch_size": ("choice", [64, 128]),
                                "replay.her_k": ("randint", [2, 9])}
    assert set_items({"ddpg.actor_lr": 1e-5, "ddpg.batch_size": 64}) == [
        "--set", "ddpg.actor_lr=1.0e-05", "--set", "ddpg.batch_size=64"]


def test_evaluations_are_read_as_the_trainer_writes_them(tmp_path: Path) -> None:
    metrics = tmp_path / "metrics.csv"
    metrics.write_text("epoch,eval_success,env_steps\n0,,10\n1,0.25,20\n2,,30\n3,0.5")
    assert eval_rows(metrics, 0) == [(2, 0.25)]  # the last line is still being written
    metrics.write_text(metrics.read_text() + ",40\n")
    assert eval_rows(metrics, 1) == [(4, 0.5)]
    assert eval_rows(tmp_path / "none.csv", 0) == []


def test_the_shipped_search_spaces_load() -> None:
    spaces = sorted((Path(__file__).resolve().parents[2] / "docs" / "search-spaces").glob(
        "*.yaml"))
    assert spaces
    for path in spaces:
        assert load_space(path)
