"""Run records (``run_records``): what a finished run leaves in git, and how it comes back.

Synthetic run folders here (the files ``experiments`` writes, with made-up numbers); the real
grid's records are tested in test_experiments.py on really trained tiny runs.
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import pytest

from pccl_agent.research import run_records
from pccl_agent.research.run_records import (
    is_complete,
    is_record,
    read_metrics_text,
    record_all,
    restore_record,
    write_record,
)

METRICS = "epoch,epsilon,eval_success\n0,0.05,\n1,0.05,0.25\n"


def make_run(path: Path, *, evaluated: bool = True) -> Path:
    """A complete run's files without a checkpoint (records of real policies are tested on
    the trained tiny grid in test_experiments.py)."""
    path.mkdir(parents=True)
    (path / "provenance.json").write_text(json.dumps(
        {"commit": "0" * 40, "dirty": False,
         "spec": {"group": "dense/pccl", "reward": "dense", "curriculum": "pccl", "seed": 0,
                  "epochs": 2, "sets": []}}))
    (path / "config.yaml").write_text("train:\n  epochs: 2\n")
    (path / "metrics.csv").write_text(METRICS)
    (path / "summary.json").write_text('{"env_steps": 2000}')
    if evaluated:
        for name in run_records.EVAL_FILES.values():
            (path / name).write_text('{"epoch": 2, "episodes": 4, "results": []}')
    return path


def test_a_record_holds_the_small_files_and_the_metrics_gzipped(tmp_path: Path) -> None:
    run = make_run(tmp_path / "runs" / "paper" / "dense-pccl-s0")
    record = tmp_path / "records" / "paper" / "dense-pccl-s0"
    write_record(run, record)
    assert is_record(record)
    assert sorted(p.name for p in record.iterdir()) == sorted(
        [*run_records.RECORD_FILES, "metrics.csv.gz"])  # no checkpoint here, so no policy
    assert gzip.decompress((record / "metrics.csv.gz").read_bytes()).decode() == METRICS
    assert read_metrics_text(record) == read_metrics_text(run) == METRICS
    first = (record / "metrics.csv.gz").read_bytes()
    write_record(run, record, replace=True)  # rewriting an unchanged run changes no byte
    assert (record / "metrics.csv.gz").read_bytes() == first
    assert [p.name for p in record.parent.iterdir()] == ["dense-pccl-s0"]  # no staging left
    assert record.stat().st_mode & 0o777 == 0o755


def test_an_unfinished_run_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", evaluated=False)
    with pytest.raises(ValueError, match="not a complete experiment run"):
        write_record(run, tmp_path / "records" / "g" / "run")
    assert not (tmp_path / "records").exists()


def test_restore_makes_a_complete_run_that_says_where_it_came_from(tmp_path: Path) -> None:
    record = tmp_path / "records" / "paper" / "dense-pccl-s0"
    write_record(make_run(tmp_path / "run"), record)
    restored = tmp_path / "fresh" / "paper" / "dense-pccl-s0"
    restore_record(record, restored)
    assert is_complete(restored) and (restored / "metrics.csv").read_bytes() == METRICS.encode()
    assert not (restored / "checkpoint.pt").exists()
    provenance = json.loads((restored / "provenance.json").read_text())
    assert provenance["restored_from_record"] == str(record)
    assert provenance["commit"] == "0" * 40
    with pytest.raises(FileExistsError):  # never over a run folder
        restore_record(record, restored)
    (record / "summary.json").unlink()
    with pytest.raises(ValueError, match="not a whole run record"):
        restore_record(record, tmp_path / "elsewhere")
    assert not (tmp_path / "elsewhere").exists()


def test_record_all_records_each_complete_run_once(tmp_path: Path) -> None:
    root, records = tmp_path / "runs", tmp_path / "records"
    make_run(root / "paper" / "dense-pccl-s0")
    make_run(root / "paper" / "dense-ddpg-s0", evaluated=False)  # still training
    assert record_all(root, records) == (["paper/dense-pccl-s0"], [])
    assert record_all(root, records) == ([], [])
    restore_record(records / "paper" / "dense-pccl-s0", root / "paper-copy" / "dense-pccl-s0")
    # a restored run elsewhere (another grid's cell) has no record at its own place yet
    assert record_all(root, records) == (["paper-copy/dense-pccl-s0"], [])
    # a staging folder an interrupted restore left behind is not a run
    make_run(root / "paper" / ".dense-ddpg-s1-x1y2")
    assert record_all(root, records) == ([], [])


def test_a_record_is_never_replaced_unless_asked(tmp_path: Path) -> None:
    record = tmp_path / "records" / "paper" / "dense-pccl-s0"
    write_record(make_run(tmp_path / "run"), record)
    other = make_run(tmp_path / "other")
    (other / "metrics.csv").write_text("epoch\n0\n")
    with pytest.raises(FileExistsError, match="not replaced"):
        write_record(other, record)
    assert read_metrics_text(record) == METRICS
    write_record(other, record, replace=True)
    assert read_metrics_text(record) == "epoch\n0\n"
    assert [p.name for p in record.parent.iterdir()] == ["dense-pccl-s0"]


def test_cli_records_and_refuses_a_missing_root(tmp_path: Path,
                                                capsys: pytest.CaptureFixture) -> None:
    make_run(tmp_path / "runs" / "paper" / "dense-pccl-s0")
    args = ["--root", str(tmp_path / "runs"), "--records", str(tmp_path / "records")]
    assert run_records.main(args) == 0
    assert "recorded paper/dense-pccl-s0" in capsys.readouterr().out
    assert run_records.main(["--root", str(tmp_path / "nope"), "--records",
                             str(tmp_path / "r")]) == 2
    assert "no run folder" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_checkpoint_that_cannot_be_exported_leaves_a_record_without_a_policy(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = make_run(tmp_path / "runs" / "paper" / "dense-pccl-s0")
    (run / "checkpoint.pt").write_bytes(b"x" * 1000)  # truncated / foreign
    records = tmp_path / "records"
    note = write_record(run, records / "paper" / "dense-pccl-s0")
    assert note is not None and note.startswith("recorded without its policy: its policy "
                                                "cannot be exported")
    record = records / "paper" / "dense-pccl-s0"
    assert is_record(record) and sorted(p.name for p in record.iterdir()) == sorted(
        [*run_records.RECORD_FILES, "metrics.csv.gz"])  # the numbers, no half policy
    assert [p.name for p in (records / "paper").iterdir()] == ["dense-pccl-s0"]
    shutil.rmtree(record)  # start over: record_all says the same on stderr
    assert record_all(tmp_path / "runs", records) == (["paper/dense-pccl-s0"], [])
    assert "recorded without its policy" in capsys.readouterr().err
    assert write_record(make_run(tmp_path / "bare"), tmp_path / "r2") == (
        f"recorded without its policy: {tmp_path / 'bare'} has no checkpoint.pt or policy.pt")


def test_a_run_held_by_a_train_process_is_not_recorded(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    from pccl_agent.training.run_lock import RunFolderLock

    run = make_run(tmp_path / "runs" / "paper" / "dense-pccl-s0")
    with RunFolderLock(run):  # e.g. a train --resume extending the run
        assert record_all(tmp_path / "runs", tmp_path / "records") == ([], [])
    assert "in use by another train process" in capsys.readouterr().err
    assert record_all(tmp_path / "runs", tmp_path / "records") == (
        ["paper/dense-pccl-s0"], [])


def test_same_run_compares_summary_and_evaluations(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    record = tmp_path / "records" / "g" / "run"
    write_record(run, record)
    assert run_records.same_run(run, record)
    assert not run_records.add_policy(run, record)  # the run has no checkpoint or policy
    (run / "summary.json").write_text('{"env_steps": 2001}')
    assert not run_records.same_run(run, record)


def test_compare_results_wants_equal_successes_and_close_errors() -> None:
    rung = {"epsilon": 0.05, "successes": 3, "mean_pos_err": 0.1, "median_pos_err": 0.1,
            "mean_orient_err": 0.2, "median_orient_err": 0.2}
    compare = run_records.compare_results
    assert compare([rung], [rung]) == ([], 0.0)
    problems, drift = compare([rung], [dict(rung, mean_pos_err=0.1 + 2e-5)])
    assert problems == [] and drift == pytest.approx(2e-5)  # another CPU's rounding
    assert compare([rung], [dict(rung, successes=4)])[0] == [
        "epsilon 0.05: 4 successes, recorded 3"]
    assert "median_orient_err" in compare([rung], [dict(rung, median_orient_err=0.2003)])[0][0]
    assert compare([rung], [dict(rung, epsilon=0.02)])[0] == ["the precisions differ"]


def test_another_machine_may_differ_by_three_sds_of_two_draws_and_no_more() -> None:
    allowance = run_records.cross_machine_allowance
    assert [allowance(s, 100) for s in (100, 99, 85, 67, 50, 0)] == [1, 5, 16, 20, 22, 1]
    rung = {"epsilon": 0.02, "episodes": 100, "successes": 99, "mean_pos_err": 0.018,
            "median_pos_err": 0.017, "mean_orient_err": 0.016, "median_orient_err": 0.012}
    compare = run_records.compare_results
    five_apart = dict(rung, successes=94, median_orient_err=0.2)  # a median among failures
    assert compare([rung], [five_apart], same_machine=False)[0] == []
    assert compare([rung], [five_apart])[0]  # never on the machine that made the record
    six = compare([rung], [dict(rung, successes=93)], same_machine=False)[0]
    assert six == ["epsilon 0.02: 93 successes, recorded 99 (more than 5 apart)"]


def test_verify_refuses_a_record_without_a_policy(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    record = tmp_path / "records" / "g" / "run"
    write_record(make_run(tmp_path / "run"), record)
    # every record is tried, and each one that cannot be verified is named
    assert run_records.main(["--verify", str(record), str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert "has no policy.pt" in err and "not a whole run record" in err


def test_an_interrupt_stops_the_whole_verify(monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture) -> None:
    tried = []

    def interrupted(record_dir: Path):
        tried.append(record_dir)
        raise KeyboardInterrupt

    monkeypatch.setattr(run_records, "verify_record", interrupted)
    assert run_records.main(["--verify", "a", "b"]) == 130
    assert tried == [Path("a")] and "interrupted at a" in capsys.readouterr().err
