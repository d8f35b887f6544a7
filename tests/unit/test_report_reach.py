"""The time-to-learn table of the results report: the first evaluation at or above a
success rate, read from each run's metrics, over the seeds that got there."""

from __future__ import annotations

from pathlib import Path

from pccl_agent.research.report import reach_table
from pccl_agent.research.run_stats import REACH_THRESHOLDS, Run, cell_summary, first_reach


def run(seed: int, successes: list[float | str], eval_every: int = 10) -> Run:
    """A finished run whose evaluations (every ``eval_every`` epochs) had ``successes``."""
    metrics = []
    for i, success in enumerate(successes):
        epoch = (i + 1) * eval_every - 1
        metrics.append({"epoch": str(epoch), "eval_success": str(success),
                        "env_steps": str(1000 * (epoch + 1)), "wall_s": str(2.0 * (epoch + 1))})
        metrics.append({"epoch": str(epoch + 1), "eval_success": "",  # not an eval epoch
                        "env_steps": str(1000 * (epoch + 2)), "wall_s": str(2.0 * (epoch + 2))})
    evaluation = {"results": [{"epsilon": e, "success_rate": 0.5, "median_pos_err": 0.01,
                               "median_orient_err": 0.01} for e in (0.01, 0.02, 0.05, 0.1)]}
    return Run(Path(f"run-s{seed}"), "dense/pccl", "dense", seed,
               {"curriculum": {"em": 0.05}, "train": {"epochs": len(metrics)}},
               {"commit": "c" * 40, "dirty": False}, metrics,
               {"env_steps": 1, "wall_s": 1.0}, {"kinematic": evaluation,
                                                  "standin": evaluation})


def test_first_reach_is_the_first_evaluation_at_or_above_the_threshold() -> None:
    r = run(0, [0.1, 0.3, 0.2, 0.9, 0.95])
    assert first_reach(r, 0.25) == {"epoch": 20, "env_steps": 20_000.0, "wall_s": 40.0}
    assert first_reach(r, 0.9) == {"epoch": 40, "env_steps": 40_000.0, "wall_s": 80.0}
    assert first_reach(r, 0.99) is None
    assert first_reach(run(1, []), 0.25) is None


def test_the_table_counts_only_seeds_that_got_there() -> None:
    assert REACH_THRESHOLDS == (0.25, 0.9)
    cell = cell_summary([run(0, [0.3, 0.9]), run(1, [0.1, 0.3]), run(2, [0.0, 0.0])])
    assert cell["reach"]["0.25"]["seeds"] == [0, 1]
    assert cell["reach"]["0.25"]["epoch"]["per_seed"] == [10, 20]
    assert cell["reach"]["0.9"]["seeds"] == [0]
    lines = reach_table({"dense/pccl": cell})
    at_quarter = next(line for line in lines if ">= 0.25" in line)
    assert "2 of 3" in at_quarter and "15 ± 7" in at_quarter and "15,000 ± 7,071" in at_quarter
    at_ninety = next(line for line in lines if ">= 0.9" in line)
    assert "1 of 3" in at_ninety and "| 20 |" in at_ninety and "20,000" in at_ninety
    none = reach_table({"dense/pccl": cell_summary([run(0, [0.0])])})
    assert any("0 of 1 | - | - | - |" in line for line in none)


def test_the_headline_compares_pccl_with_the_baseline_per_reward() -> None:
    from pccl_agent.research.report import headline
    from pccl_agent.research.statistics import mean_std

    def cell(success: list[float], steps: list[float]) -> dict:
        return {"seeds": list(range(len(success))), "e_m": 0.02,
                "final_eval_success": mean_std(success), "env_steps": mean_std(steps)}

    cells = {"dense/ddpg": cell([0.9, 1.0], [800.0, 800.0]),
             "dense/pccl": cell([0.98, 0.98], [600.0, 600.0]),
             "sparse/pccl": cell([0.9], [100.0])}  # no sparse baseline: no sparse line
    (line,) = headline("g", cells)
    assert "`g`, dense: PCCL 0.98 ± 0.00 (n=2)" in line
    assert "DDPG at fixed e_m 0.95 ± 0.07 (n=2)" in line and "e_m = 0.02" in line  # sample SD
    assert "25% fewer env steps (600 against 800)" in line
    cells["dense/pccl"] = cell([0.98], [1000.0])
    assert "25% more env steps" in headline("g", cells)[0]


def test_the_per_seed_table_pairs_seeds_both_methods_finished() -> None:
    from pccl_agent.research.report import headline, per_seed_table
    from pccl_agent.research.statistics import mean_std, seed_tally

    def cell(seeds: list[int], success: list[float]) -> dict:
        return {"seeds": seeds, "e_m": 0.05, "final_eval_success": mean_std(success),
                "env_steps": mean_std([1000.0] * len(seeds))}

    # Seed 3 has no baseline run yet: it is left out of the pairs, not paired with seed 2's.
    cells = {"dense/ddpg": cell([0, 1, 2], [0.27, 0.30, 0.13]),
             "dense/pccl": cell([0, 1, 2, 3], [0.39, 0.30, 0.11, 0.50])}
    lines = per_seed_table(cells)
    assert "| dense, seed | 0 | 1 | 2 |" in lines
    assert "| PCCL - DDPG | +0.12 | +0.00 | -0.02 |" in lines
    tally = "ahead on 1, level on 1, behind on 1 of 3 seeds (one-sided sign test p = 0.75)"
    assert f"dense: PCCL {tally}." in lines
    assert headline("g", cells)[0].endswith(f"; PCCL {tally}.")
    # 0.29 and 0.28999999 are the same 29 successes of 100: level, not ahead.
    assert seed_tally([(0, 0.29, 0.29 - 1e-12)]) == "level on 1 of 1 seeds"
    assert per_seed_table({"dense/pccl": cells["dense/pccl"]}) == []


def test_the_sign_test_is_exact() -> None:
    from pccl_agent.research.statistics import sign_test_p

    assert sign_test_p(9, 0) == 0.5 ** 9          # nine of nine: 1/512
    assert sign_test_p(4, 1) == 6 / 32            # C(5,4) + C(5,5) of 2^5
    assert sign_test_p(0, 3) == 1.0
    assert sign_test_p(1, 1) == 0.75
