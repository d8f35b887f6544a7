"""The precision-target lines of the results report: read from the rows, never typed in."""

from __future__ import annotations

from pccl_agent.research.report import _precision_targets
from pccl_agent.research.statistics import mean_std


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


def paper_cell(success: list[float], steps: float, em: float = 0.02) -> dict:
    return {"seeds": list(range(len(success))), "e_m": em,
            "final_eval_success": mean_std(success), "env_steps": mean_std([steps])}


def test_the_papers_claims_are_checked_per_reward_from_the_cells() -> None:
    from pccl_agent.research.report import paper_claims

    cells = {"dense/ddpg": paper_cell([0.98, 0.97], 800.0),
             "dense/pccl": paper_cell([0.99, 0.98, 0.97], 600.0),  # mean 0.98: met
             "sparse/ddpg": paper_cell([0.6], 900.0),
             "sparse/pccl": paper_cell([0.70, 0.72], 500.0)}  # 0.71 < 0.715
    (line,) = paper_claims("g", cells)
    assert line.startswith("- `g` against the paper's claims, at e_m = 0.02: ")
    dense, sparse = line.split("; sparse")
    assert "dense PCCL 0.98 against >= 0.98, in fewer env steps" in dense
    assert "**met**" in dense
    assert "**not met**" in sparse and "the baseline 0.60" in sparse
    # as accurate as PCCL must be, but slower than the baseline: the dense claim fails
    slower = {**cells, "dense/pccl": paper_cell([1.0], 900.0)}
    assert "in more env steps than the baseline: **not met**" in paper_claims("g", slower)[0]
    # a grid without both methods of a reward makes no claim about it
    assert paper_claims("g", {"dense/pccl": cells["dense/pccl"]}) == []
