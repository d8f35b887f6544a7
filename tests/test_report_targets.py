"""The precision-target lines of the results report: read from the rows, never typed in."""

from __future__ import annotations

from pccl_agent.report import _precision_targets
from pccl_agent.run_stats import mean_std


def cell(rates: list[float], wall_s: float = 800.0, epochs: int = 1500) -> dict:
    return {"seeds": list(range(len(rates))), "epochs": [epochs] * len(rates),
            "wall_s": mean_std([wall_s] * len(rates)),
            "ladder_kinematic": {"0.02": mean_std(rates)}}


def test_the_best_row_per_reward_is_judged_against_its_target() -> None:
    cells = {"a": cell([0.99, 0.98, 1.00]), "b": cell([0.90, 0.91]),
             "s": cell([0.96, 0.96, 0.97]), "lucky": cell([1.0])}
    rewards = {"a": "dense", "b": "dense", "s": "sparse", "lucky": "dense"}
    lines = _precision_targets(cells, rewards)
    dense = next(line for line in lines if line.startswith("- dense"))
    sparse = next(line for line in lines if line.startswith("- sparse"))
    # 0.99 on average is met although fmean gives 0.98999...; one seed never counts.
    assert "`a`" in dense and "**met**" in dense and "n=3" in dense
    assert "`s`" in sparse and "**met**" in sparse


def test_too_slow_too_long_or_too_low_is_not_met() -> None:
    rewards = {"x": "dense"}
    for c in (cell([0.99, 0.99], wall_s=31 * 60), cell([0.99, 0.99], epochs=3500),
              cell([0.98, 0.99])):
        (line,) = [ln for ln in _precision_targets({"x": c}, rewards) if ln.startswith("-")]
        assert "**not met**" in line


def test_no_multi_seed_rows_no_lines() -> None:
    assert _precision_targets({"x": cell([1.0])}, {"x": "dense"}) == []
