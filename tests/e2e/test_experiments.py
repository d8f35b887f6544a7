"""The experiment runner, the results report and the Fig. 1 render, end to end on tiny runs.

One module-scoped tiny grid (two 2-epoch runs, 4-goal evaluations) is really trained and
evaluated by subprocesses, exactly as ``make experiments`` does; the tests then check the
skip/resume logic, the report and summary.json it feeds, and a render of its policy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pccl_agent.apps.train import build_parser, resolve_config
from pccl_agent.research import (
    experiments,
    figures,
    grids,
    recipes,
    report,
    run_records,
    scheduler,
)
from pccl_agent.research.grids import Grid, RunSpec
from pccl_agent.research.run_records import is_complete
from pccl_agent.research.scheduler import commands_for, run_grid
from pccl_agent.training.machine import cpu_model

TINY = ("train.eval_goals=4", "train.checkpoint_every=1")


def test_paper_grid_is_reward_by_method_by_seed_with_scaled_decay() -> None:
    grid = grids.paper_grid(seeds=3, epochs=300, eval_every=10)
    assert grid.name == "paper-300ep"
    assert len(grid.specs) == 2 * 2 * 3
    assert {(s.reward, s.curriculum) for s in grid.specs} == {
        ("dense", "none"), ("dense", "pccl"), ("sparse", "none"), ("sparse", "pccl")}
    assert len({s.name for s in grid.specs}) == len(grid.specs)  # one folder per run
    assert grids.paper_grid(10, 3000, 100).name == "paper"


def test_the_precise_recipe_grid_is_the_presets_rows_and_their_baselines() -> None:
    grid = grids.paper_grid(seeds=2, epochs=1500, eval_every=50, recipe="precise")
    # a revision of the recipe is its own grid, so no record of another revision meets it
    assert recipes.RECIPE_REVISIONS["precise"] == 2
    assert grid.name == "paper-precise-v2-1500ep"
    for spec in grid.specs:
        assert spec.sets == recipes.ABLATIONS[
            recipes.RECIPE_ROWS["precise"][spec.reward]][2]
        # every cell is an ablation row too, so a finished row is reused, not retrained
        assert (spec.reward, spec.curriculum, spec.sets) in recipes.ABLATIONS.values()
    assert {s.curriculum for s in grid.specs} == {"none", "pccl"}
    with pytest.raises(ValueError, match="unknown recipe"):
        grids.paper_grid(1, 10, 10, recipe="fastest")


def test_recipe_is_refused_for_the_ablation_grid(capsys: pytest.CaptureFixture,
                                                 tmp_path: Path) -> None:
    args = ["--grid", "ablations", "--recipe", "precise", "--root", str(tmp_path),
            "--records", str(tmp_path / "records"), "--report", ""]
    assert experiments.main(args) == 2
    assert "--recipe is for the paper grid" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("reward", "curriculum", "kind", "e0", "decay"), [
    ("dense", "pccl", "power", 0.15, 100),  # 1000 * 300 / 3000
    ("sparse", "pccl", "power", 0.25, 250),  # 2500 * 300 / 3000
    ("dense", "none", "constant", 0.15, 100),
])
def test_run_spec_arguments_resolve_to_the_intended_config(
        reward: str, curriculum: str, kind: str, e0: float, decay: int, tmp_path: Path) -> None:
    spec = RunSpec("x", reward, curriculum, seed=4, epochs=300, eval_every=10,
                   sets=("ddpg.batch_size=64",))
    config = resolve_config(build_parser().parse_args(spec.train_args(tmp_path / "run")))
    assert config.task.reward == reward
    assert config.curriculum.kind == kind
    assert config.curriculum.e0 == e0
    assert config.curriculum.decay_epochs == decay
    assert config.train.transport == "inproc"
    assert (config.train.seed, config.train.epochs, config.train.eval_every) == (4, 300, 10)
    assert config.ddpg.batch_size == 64
    assert config.train.run_dir == str(tmp_path / "run")
    # an interrupted grid run resumes exactly: its replay is saved with each checkpoint
    assert config.train.persist_replay and config.train.checkpoint_every == 100
    own = RunSpec("x", reward, curriculum, 4, 300, 10, ("train.checkpoint_every=7",))
    assert resolve_config(build_parser().parse_args(own.train_args(tmp_path / "run"))
                          ).train.checkpoint_every == 7  # a spec's own sets win


def test_unknown_ablation_and_bad_counts_are_refused(capsys: pytest.CaptureFixture,
                                                     tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown ablation"):
        grids.ablation_grid(1, 10, 10, ["no-such-row"])
    # a regression must not run a grid, nor touch the repository's records
    safe = ["--root", str(tmp_path), "--records", str(tmp_path / "records"), "--report", ""]
    assert experiments.main(["--seeds", "0", *safe]) == 2
    assert "--seeds must be >= 1" in capsys.readouterr().err
    assert experiments.main(["--grid", "ablations", "--only", "nope", *safe]) == 2
    assert list(tmp_path.iterdir()) == []


def test_every_ablation_row_is_a_valid_config(tmp_path: Path) -> None:
    for spec in grids.ablation_grid(1, 30, 10).specs:
        resolve_config(build_parser().parse_args(spec.train_args(tmp_path / spec.name)))


def test_commands_for_a_fresh_a_resumable_and_a_finished_run(tmp_path: Path) -> None:
    spec = RunSpec("dense/pccl", "dense", "pccl", 0, 5, 5)
    run = tmp_path / "run"
    fresh = commands_for(spec, run)
    assert [c[2] for c in fresh] == ["pccl_agent.apps.train", "pccl_agent.apps.evaluate",
                                     "pccl_agent.apps.evaluate"]
    assert "--resume" not in fresh[0]
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    assert commands_for(spec, run)[0][3:5] == ["--resume", str(run)]
    for name in ("summary.json", "eval_kinematic.json", "eval_real_standin.json"):
        (run / name).write_text("{}")
    assert commands_for(spec, run) == []
    assert is_complete(run)


# -- a real tiny grid ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Grid, list[str]]:
    base = tmp_path_factory.mktemp("experiments")
    root = base / "runs"  # its records go to base / "records"
    grid = Grid("paper-2ep", [RunSpec(f"dense/{m}", "dense", c, 0, 2, 1, TINY)
                              for m, c in grids.METHODS.items()])
    failures = run_grid(grid, root, jobs=2, eval_episodes=4, records=base / "records")
    return root, grid, failures


@pytest.mark.slow
def test_tiny_grid_trains_evaluates_and_is_not_redone(tiny_grid) -> None:
    root, grid, failures = tiny_grid
    assert failures == []
    for spec in grid.specs:
        run = root / grid.name / spec.name
        assert is_complete(run)
        provenance = json.loads((run / "provenance.json").read_text())
        assert len(provenance["commit"]) == 40 or provenance["commit"] == "unknown"
        assert provenance["machine"]["cpu"] == cpu_model()
        assert provenance["machine"]["cores"] == str(os.cpu_count())
        assert provenance["spec"]["group"] == spec.group
        standin = json.loads((run / "eval_real_standin.json").read_text())
        assert standin["arm_mode"] == "dynamic"
        assert standin["position_noise_std"] == grids.REAL_ROBOT_STANDIN[
            "position_noise_std"]
        assert standin["actuation_delay_s"] == grids.REAL_ROBOT_STANDIN[
            "actuation_delay_s"]
        assert {r["epsilon"] for r in standin["results"]} == {0.01, 0.02, 0.05, 0.1}
        assert all(r["episodes"] == 4 for r in standin["results"])
        config = yaml.safe_load((run / "config.yaml").read_text())
        assert config["train"]["persist_replay"] is True  # saved while it trained ...
        assert not (run / "replay.pt").exists()  # ... and deleted once it completed
        assert not (run / "replay").exists()
    stamps = {p: p.stat().st_mtime_ns for p in (root / grid.name).rglob("summary.json")}
    assert run_grid(grid, root, jobs=2, eval_episodes=4) == []  # nothing left to do
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps


@pytest.mark.slow
def test_an_identical_finished_run_is_copied_not_retrained(tiny_grid, tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    copy = tmp_path / "root"
    subprocess.run(["cp", "-r", str(root), str(copy)], check=True)
    spec = grid.specs[1]  # dense/pccl
    other = Grid("paper-again-2ep", [RunSpec("dense/pccl", spec.reward, spec.curriculum,
                                             spec.seed, spec.epochs, spec.eval_every,
                                             spec.sets)])
    source = copy / grid.name / spec.name
    assert scheduler.find_identical_run(other.specs[0], copy, eval_episodes=4) == source
    # more goals per evaluation, another seed or another config: not the same run
    assert scheduler.find_identical_run(other.specs[0], copy, eval_episodes=5) is None
    for changed in (RunSpec("x", "dense", "pccl", 1, 2, 1, TINY),
                    RunSpec("x", "dense", "pccl", 0, 2, 1, (*TINY, "ddpg.batch_size=64")),
                    RunSpec("x", "dense", "pccl", 0, 2, 2, TINY)):
        assert scheduler.find_identical_run(changed, copy, eval_episodes=4) is None
    assert run_grid(other, copy, jobs=1, eval_episodes=4) == []
    reused = copy / other.name / spec.name
    assert is_complete(reused)
    assert (reused / "summary.json").read_text() == (source / "summary.json").read_text()
    # the log is the source's: nothing ran after the copy
    assert (reused / "experiment.log").read_text() == (source / "experiment.log").read_text()
    provenance = json.loads((reused / "provenance.json").read_text())
    assert provenance["reused_from"] == f"{grid.name}/{spec.name}"
    assert provenance["commit"] == json.loads((source / "provenance.json").read_text())[
        "commit"]
    # a copy of the copy still names the run that trained it
    third = copy / "paper-third-2ep" / spec.name
    scheduler.adopt_run(reused, third, spec, copy)
    assert json.loads((third / "provenance.json").read_text())["reused_from"] == \
        f"{grid.name}/{spec.name}"
    report.write_report(copy, tmp_path / "out")
    text = (tmp_path / "out" / "README.md").read_text()
    assert f"copy of {grid.name}/{spec.name}" in text
    # --no-reuse trains it afresh instead
    fresh = Grid("paper-fresh-2ep", other.specs)
    assert run_grid(fresh, copy, jobs=1, eval_episodes=4, reuse=False) == []
    assert "reused_from" not in json.loads(
        (copy / fresh.name / spec.name / "provenance.json").read_text())


@pytest.mark.slow
def test_report_and_summary_are_read_from_the_runs(tiny_grid, tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    (tmp_path / "results").mkdir()
    for name in ("fig1.png", "fig1-precise.png"):  # rendered separately; listed if present
        (tmp_path / "results" / name).write_bytes(b"png")
    (tmp_path / "results" / "2026-01-01").mkdir()  # an earlier report, kept as it was
    (tmp_path / "results" / "2026-01-01" / "README.md").write_text("# old\n")
    readme = report.write_report(root, tmp_path / "results")
    text = readme.read_text()
    assert "- [`2026-01-01/`](2026-01-01/README.md)" in text
    assert text.index("![Fig. 1](fig1.png)") < text.index("![Fig. 1](fig1-precise.png)")
    assert "Shortened protocol: 2 epochs" in text
    assert "Table II" in text and "Table III" in text and "Precision ladder" in text
    assert (tmp_path / "results" / "fig3-paper-2ep.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "results" / "summary.json").read_text())
    cells = summary["grids"]["paper-2ep"]["cells"]
    assert set(cells) == {"dense/ddpg", "dense/pccl"}
    for group, cell in cells.items():
        run = root / grid.name / f"{group.replace('/', '-')}-s0"
        evaluated = json.loads((run / "eval_kinematic.json").read_text())
        at_em = next(r for r in evaluated["results"] if r["epsilon"] == 0.05)
        assert cell["final_eval_success"]["per_seed"] == [at_em["success_rate"]]
        trained = json.loads((run / "summary.json").read_text())
        assert cell["wall_s"]["per_seed"] == [trained["wall_s"]]
        assert cell["env_steps"]["per_seed"] == [trained["env_steps"]]
        assert cell["seeds"] == [0] and cell["epochs"] == [2] and cell["e_m"] == 0.05
        assert cell["unfinished"] == []
        assert set(cell["ladder_kinematic"]) == {"0.01", "0.02", "0.05", "0.1"}
        config = yaml.safe_load((run / "config.yaml").read_text())
        assert config["train"]["epochs"] == 2


@pytest.mark.slow
def test_unfinished_runs_are_listed_not_counted(tiny_grid, tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    copy = tmp_path / "root"
    subprocess.run(["cp", "-r", str(root), str(copy)], check=True)
    run = copy / grid.name / "dense-pccl-s0"
    (run / "eval_real_standin.json").unlink()
    report.write_report(copy, tmp_path / "out")
    cell = json.loads((tmp_path / "out" / "summary.json").read_text())[
        "grids"]["paper-2ep"]["cells"]["dense/pccl"]
    assert cell["seeds"] == [] and cell["unfinished"] == ["dense-pccl-s0"]
    assert "Unfinished runs" in (tmp_path / "out" / "README.md").read_text()


@pytest.mark.slow
def test_render_writes_fig1_of_a_trained_run(tiny_grid, tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    out = tmp_path / "fig1.png"
    proc = subprocess.run([sys.executable, "-m", "pccl_agent.apps.render", "--checkpoint",
                           str(root / grid.name / "dense-pccl-s0"), "--out", str(out),
                           "--search", "2", "--size", "160x120"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 5_000
    import matplotlib.image

    image = matplotlib.image.imread(out)
    assert image.shape[1] > 2 * image.shape[0]  # panels side by side
    assert np.std(image[..., :3]) > 0.05  # not a blank canvas
    # the figure keeps the command that made it, and the report prints it
    assert figures.figure_command(out) == (
        f"python -m pccl_agent.apps.render --checkpoint {root / grid.name / 'dense-pccl-s0'} "
        f"--out {out} --search 2 --size 160x120")
    # a run record (its exported policy, no training checkpoint) renders the same reach
    record_out = tmp_path / "fig1-record.png"
    proc = subprocess.run([sys.executable, "-m", "pccl_agent.apps.render", "--checkpoint",
                           str(root.parent / "records" / grid.name / "dense-pccl-s0"),
                           "--out", str(record_out), "--search", "2", "--size", "160x120"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split(": ", 1)[1] == (
        subprocess.run([sys.executable, "-m", "pccl_agent.apps.render", "--checkpoint",
                        str(root / grid.name / "dense-pccl-s0"), "--out", str(out),
                        "--search", "2", "--size", "160x120"], capture_output=True,
                       text=True, timeout=120).stdout.split(": ", 1)[1])


def test_report_cli_without_runs_says_so(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert report.main(["--root", str(tmp_path / "missing"), "--records",
                        str(tmp_path / "no-records"), "--out", str(tmp_path)]) == 2
    assert "run the experiments first" in capsys.readouterr().err


def test_list_prints_every_ablation_row(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    # --root/--report point at tmp_path so that a broken --list cannot start a real grid
    assert experiments.main(["--list", "--root", str(tmp_path), "--records", "",
                             "--report", ""]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in recipes.ABLATIONS)
    assert list(tmp_path.iterdir()) == []  # nothing ran


# -- run records: a grid continued on a fresh clone ------------------------------------------
@pytest.mark.slow
def test_finished_runs_are_recorded_and_a_fresh_root_restores_not_retrains(
        tiny_grid, tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    records = root.parent / "records"
    for spec in grid.specs:  # recorded as each run completed
        record = records / grid.name / spec.name
        assert run_records.is_record(record)
        assert run_records.read_metrics_text(record) == (
            root / grid.name / spec.name / "metrics.csv").read_bytes().decode()
        assert not (record / "checkpoint.pt").exists()
        assert (record / "policy.pt").stat().st_size < 0.3 * (
            root / grid.name / spec.name / "checkpoint.pt").stat().st_size
    fresh = tmp_path / "fresh-clone-runs"
    assert run_grid(grid, fresh, jobs=2, eval_episodes=4, records=records) == []
    for spec in grid.specs:
        run = fresh / grid.name / spec.name
        assert is_complete(run) and not (run / "checkpoint.pt").exists()  # nothing trained
        assert (run / "policy.pt").read_bytes() == (
            records / grid.name / spec.name / "policy.pt").read_bytes()
        assert not (run / "experiment.log").exists()
        provenance = json.loads((run / "provenance.json").read_text())
        assert provenance["restored_from_record"] == str(records / grid.name / spec.name)
    # a restored run is not recorded again over its own record
    assert run_records.record_all(fresh, records) == ([], [])
    # another grid's identical cell is copied from the record, on a root that has nothing
    spec = grid.specs[1]
    again = Grid("paper-again-2ep", [spec])
    other_root = tmp_path / "other-clone-runs"
    assert run_grid(again, other_root, jobs=1, eval_episodes=4, records=records) == []
    copied = other_root / again.name / spec.name
    assert is_complete(copied) and not (copied / "experiment.log").exists()
    assert json.loads((copied / "provenance.json").read_text())["reused_from"] == str(
        records / grid.name / spec.name)
    # the report from the records alone is the report from the run folders
    report.write_report(tmp_path / "no-runs", tmp_path / "from-records", records=records)
    report.write_report(root, tmp_path / "from-runs")
    cells = [json.loads((tmp_path / out / "summary.json").read_text())["grids"]["paper-2ep"]
             for out in ("from-records", "from-runs")]
    assert cells[0] == cells[1]
    assert "run_records --verify" in (tmp_path / "from-records" / "README.md").read_text()
    assert report.main(["--root", str(tmp_path / "no-runs"), "--records", str(records),
                        "--out", str(tmp_path / "cli")]) == 0


@pytest.mark.slow
def test_a_record_of_another_training_is_not_restored(tiny_grid, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    root, grid, _ = tiny_grid
    records = tmp_path / "records"
    subprocess.run(["cp", "-r", str(root.parent / "records"), str(records)], check=True)
    changed = Grid(grid.name, [RunSpec(s.group, s.reward, s.curriculum, s.seed, s.epochs,
                                       s.eval_every, (*s.sets, "ddpg.batch_size=64"))
                               for s in grid.specs])
    fresh = tmp_path / "runs"
    assert scheduler.restore_grid_records(changed, fresh, records, eval_episodes=4) == []
    assert "training it afresh" in capsys.readouterr().out
    assert not fresh.exists()
    # nor one evaluated on another number of goals
    assert scheduler.restore_grid_records(grid, fresh, records, eval_episodes=5) == []
    assert scheduler.restore_grid_records(grid, fresh, records, eval_episodes=4) == [
        f"{grid.name}/{s.name}" for s in grid.specs]
    # the other training, once done, does not replace the record it was refused
    record = records / grid.name / grid.specs[0].name
    before = {p.name: p.read_bytes() for p in record.iterdir()}
    other_run = tmp_path / "other-run"
    subprocess.run(["cp", "-r", str(root / grid.name / grid.specs[0].name), str(other_run)],
                   check=True)
    (other_run / "metrics.csv").write_text("epoch\n0\n")
    assert scheduler.record_run(other_run, record).startswith("not recorded")
    assert {p.name: p.read_bytes() for p in record.iterdir()} == before


@pytest.mark.slow
def test_runs_from_two_machines_are_flagged_beside_the_wall_times(tiny_grid,
                                                                   tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    copy = tmp_path / "root"
    subprocess.run(["cp", "-r", str(root), str(copy)], check=True)
    report.write_report(copy, tmp_path / "one")
    text = (tmp_path / "one" / "README.md").read_text()
    assert f"| {cpu_model()} |" in text and "machines**" not in text
    provenance_path = copy / grid.name / "dense-ddpg-s0" / "provenance.json"
    provenance = json.loads(provenance_path.read_text())
    provenance["machine"]["cpu"] = "Another CPU"
    provenance_path.write_text(json.dumps(provenance))
    report.write_report(copy, tmp_path / "two")
    text = (tmp_path / "two" / "README.md").read_text()
    assert "**These runs trained on 2 machines**" in text
    cell = json.loads((tmp_path / "two" / "summary.json").read_text())[
        "grids"]["paper-2ep"]["cells"]["dense/ddpg"]
    assert cell["machines"] == ["Another CPU"]


@pytest.mark.slow
def test_a_records_policy_gives_its_recorded_evaluations_again(tiny_grid,
                                                               capsys: pytest.CaptureFixture
                                                               ) -> None:
    root, grid, _ = tiny_grid
    records = root.parent / "records" / grid.name
    assert run_records.main(["--verify", *(str(records / s.name) for s in grid.specs)]) == 0
    out = capsys.readouterr().out
    assert out.count("ok  ") == 2 * len(grid.specs) and "DIFF" not in out
    # the exported policy acts exactly as the training checkpoint's actor
    from pccl_agent.training.policy import load_policy

    run, record = root / grid.name / "dense-pccl-s0", records / "dense-pccl-s0"
    full, exported = load_policy(run), load_policy(record)
    assert exported.checkpoint_path.name == "policy.pt" and exported.epoch == full.epoch
    obs = np.random.default_rng(0).uniform(-1, 1, (32, full.task.obs_dim))
    np.testing.assert_array_equal(full.agent.act(obs), exported.agent.act(obs))
    from pccl_agent.training.checkpoint import load_checkpoint

    saved = load_checkpoint(run / "checkpoint.pt")["agent"]
    assert load_checkpoint(record / "policy.pt")["agent"]["seed"] == saved["seed"]
    with pytest.raises(ValueError, match="policy-only"):  # it cannot resume a training
        exported.agent.load_state_dict(load_checkpoint(record / "policy.pt")["agent"])


@pytest.mark.slow
def test_a_policy_is_exported_only_at_the_evaluated_epoch(tiny_grid, tmp_path: Path) -> None:
    from pccl_agent.training.checkpoint import CheckpointError
    from pccl_agent.training.policy import PolicyError, export_policy

    root, grid, _ = tiny_grid
    run = root / grid.name / "dense-pccl-s0"
    with pytest.raises(PolicyError, match="not the evaluated policy"):
        export_policy(run, tmp_path / "p.pt", {"epoch": 3})  # a run extended since
    assert not (tmp_path / "p.pt").exists()
    with pytest.raises(CheckpointError, match=r"neither checkpoint\.pt"):
        export_policy(tmp_path, tmp_path / "p.pt")


@pytest.mark.slow
def test_a_policy_swapped_between_records_is_caught(tiny_grid, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    root, grid, _ = tiny_grid
    records = root.parent / "records" / grid.name
    copies = {}
    for spec in grid.specs:
        copies[spec.name] = tmp_path / spec.name
        subprocess.run(["cp", "-r", str(records / spec.name), str(copies[spec.name])],
                       check=True)
    a, b = copies.values()
    (a / "policy.pt").write_bytes((records / b.name / "policy.pt").read_bytes())
    (b / "policy.pt").write_bytes((records / a.name / "policy.pt").read_bytes())
    assert run_records.main(["--verify", str(a), str(b)]) == 1
    out = capsys.readouterr().out
    assert out.count("DIFF") == 4, out  # both evaluations of both records


@pytest.mark.slow
def test_a_changed_recorded_number_is_caught(tiny_grid, tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    root, grid, _ = tiny_grid
    record = tmp_path / "record"
    subprocess.run(["cp", "-r", str(root.parent / "records" / grid.name / "dense-ddpg-s0"),
                    str(record)], check=True)
    kinematic = json.loads((record / "eval_kinematic.json").read_text())
    kinematic["results"][0]["successes"] += 1
    (record / "eval_kinematic.json").write_text(json.dumps(kinematic))
    assert run_records.main(["--verify", str(record)]) == 1
    out = capsys.readouterr().out
    assert "DIFF" in out and "ok   " + str(record) + " standin" in out


@pytest.mark.slow
def test_records_made_before_policies_get_theirs_from_the_run(tiny_grid,
                                                              tmp_path: Path) -> None:
    root, grid, _ = tiny_grid
    records = tmp_path / "records"
    subprocess.run(["cp", "-r", str(root.parent / "records"), str(records)], check=True)
    for spec in grid.specs:
        (records / grid.name / spec.name / "policy.pt").unlink()
    other = records / grid.name / grid.specs[0].name
    (other / "summary.json").write_text("{}")  # a record another run made: left alone
    written, policies = run_records.record_all(root, records)
    assert written == [] and policies == [f"{grid.name}/{grid.specs[1].name}"]
    assert not (other / "policy.pt").exists()
    added = records / grid.name / grid.specs[1].name / "policy.pt"
    assert added.read_bytes() == (
        root.parent / "records" / grid.name / grid.specs[1].name / "policy.pt").read_bytes()
    assert run_records.record_all(root, records) == ([], [])
