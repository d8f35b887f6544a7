"""Statistics over seeds: sample SD, paired seeds, the sign test and its tally."""

from __future__ import annotations

import math
import statistics as stdlib

import pytest

from pccl_agent.research.statistics import mean_std, paired_seeds, seed_tally, sign_test_p


def test_mean_std_is_the_sample_sd_and_keeps_the_values() -> None:
    values = [0.9, 1.0, 0.95, 0.7]
    got = mean_std(values)
    assert got["mean"] == pytest.approx(stdlib.fmean(values))
    assert got["std"] == pytest.approx(stdlib.stdev(values))  # n - 1, not the population SD
    assert got["std"] > stdlib.pstdev(values)
    assert got["per_seed"] == values
    assert mean_std([0.5]) == {"mean": 0.5, "std": 0.0, "per_seed": [0.5]}
    assert mean_std([]) == {"mean": None, "std": None, "per_seed": []}


def test_the_sign_test_is_the_exact_binomial_tail() -> None:
    assert sign_test_p(10, 0) == pytest.approx(1 / 1024)
    assert sign_test_p(7, 2) == pytest.approx(sum(math.comb(9, k) for k in range(7, 10)) / 512)
    assert sign_test_p(0, 3) == 1.0


def test_pairs_are_matched_by_seed_and_the_tally_counts_levels() -> None:
    ddpg = {"seeds": [0, 1, 2], "final_eval_success": {"per_seed": [0.5, 0.9, 0.8]}}
    pccl = {"seeds": [0, 2, 3], "final_eval_success": {"per_seed": [0.6, 0.8, 1.0]}}
    pairs = paired_seeds(ddpg, pccl)
    assert pairs == [(0, 0.5, 0.6), (2, 0.8, 0.8)]  # seed 3 has no baseline
    tally = seed_tally(pairs)
    assert tally.startswith("ahead on 1, level on 1 of 2 seeds")
    assert "p = 0.5" in tally
