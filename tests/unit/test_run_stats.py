"""The per-run table (``python -m pccl_agent.research.run_stats``) read from committed run records:
the numbers docs/benchmarks.md reports for paper-grid seed 7, dense."""

from __future__ import annotations

from pathlib import Path

import pytest

from pccl_agent.research.run_stats import _load_run as load_run
from pccl_agent.research.run_stats import cell_summary, main, run_table

RECORDS = Path(__file__).resolve().parents[2] / "docs" / "results" / "runs"
SEED7 = [RECORDS / "paper" / name for name in ("dense-ddpg-s7", "dense-pccl-s7")]


def test_rows_come_from_the_records() -> None:
    lines = run_table([load_run(p) for p in SEED7]).splitlines()
    assert lines[0].startswith("| run | 0.01 | 0.02 | 0.05 (e_m) | 0.10 | stand-in at e_m")
    assert lines[2] == ("| dense DDPG s7 | 0.00 | 0.01 | 0.27 | 0.67 | 0.23 | 8.5 cm "
                        "| 2,549,671 | epoch 2000 | 42.0 min |")
    assert lines[3] == ("| dense PCCL s7 | 0.00 | 0.02 | 0.29 | 0.76 | 0.31 | 7.3 cm "
                        "| 2,392,528 | epoch 2500 | 41.9 min |")


def test_a_threshold_no_evaluation_reached_reads_never() -> None:
    table = run_table([load_run(SEED7[1])], reach_threshold=0.9)
    assert "first >= 90 %" in table and "| never |" in table


def test_runs_of_different_precision_are_refused(capsys: pytest.CaptureFixture) -> None:
    precise = RECORDS / "paper-precise-v2-1500ep" / "dense-pccl-s0"
    with pytest.raises(SystemExit):
        main([str(SEED7[0]), str(precise)])
    assert "different e_m" in capsys.readouterr().err


def test_a_folder_without_a_config_is_a_clear_error(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert "not a run folder of `experiments` or a run record" in capsys.readouterr().err
    (tmp_path / "config.yaml").write_text("train: {}\n")  # a plain `train` run folder
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert "needs provenance.json" in capsys.readouterr().err


def test_a_cell_with_held_out_seeds_reports_each_seed_set_by_seed_order() -> None:
    """The any-pose row of ablations-300ep: seeds 0-9 tuned it, 10-19 were trained after."""
    row = "log-reward+any-pose+arms-10+hidden-256x256+batch-256x32+ik-step+gain-1+em-0.01"
    runs = [load_run(RECORDS / "ablations-300ep" / f"{row}-s{seed}") for seed in range(20)]
    cell = cell_summary(list(reversed(runs)))
    assert cell["seeds"] == list(range(20))
    tuning, held_out = cell["by_seed_set"]["tuning"], cell["by_seed_set"]["held_out"]
    assert tuning["seeds"] == list(range(10)) and held_out["seeds"] == list(range(10, 20))
    for which in ("kinematic", "standin"):
        pooled = cell[f"ladder_{which}"]["0.01"]["mean"]
        halves = (tuning[f"ladder_{which}"]["0.01"]["mean"]
                  + held_out[f"ladder_{which}"]["0.01"]["mean"]) / 2
        assert pooled == pytest.approx(halves)
    assert tuning["ladder_kinematic"]["0.01"]["mean"] == pytest.approx(0.996)
    assert held_out["ladder_kinematic"]["0.01"]["mean"] == pytest.approx(0.969)
    assert "by_seed_set" not in cell_summary(runs[:10])
