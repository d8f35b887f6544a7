"""Statistics over seeds: means and SDs, paired seeds and the sign test between methods.

The report's claims compare methods on the same seeds (a seed fixes the evaluation goals),
so these work on the cell summaries of ``run_stats.cell_summary``: plain dicts, no runs.
"""

from __future__ import annotations

import math
from statistics import fmean, stdev
from typing import Any


def mean_std(values: list[float]) -> dict[str, Any]:
    """Mean, sample SD (n - 1 in the denominator: the seeds are a sample of all seeds) and
    the values themselves, so a table can show n and spread.

    Args:
        values: One value per seed.

    Returns:
        ``{"mean", "std", "per_seed"}``; mean and std are None for no values, std is 0.0
        for one.
    """
    return {"mean": fmean(values) if values else None,
            "std": stdev(values) if len(values) > 1 else 0.0 if values else None,
            "per_seed": values}


def empty_replay_runs(cell: dict[str, Any]) -> list[str]:
    """The run folders of a cell that went on from an empty replay buffer after a resume."""
    return [r["folder"] for r in cell.get("runs", [])
            if any(not x.get("replay_restored") for x in r.get("resumes") or [])]


def paired_seeds(ddpg: dict[str, Any], pccl: dict[str, Any]) -> list[tuple[int, float, float]]:
    """(seed, DDPG success, PCCL success) at e_m for every seed both cells finished: a seed
    fixes the evaluation goals, so the pair is the like-for-like comparison."""
    baseline = dict(zip(ddpg["seeds"], ddpg["final_eval_success"]["per_seed"], strict=True))
    return [(seed, baseline[seed], rate) for seed, rate in
            zip(pccl["seeds"], pccl["final_eval_success"]["per_seed"], strict=True)
            if seed in baseline]


def sign_test_p(ahead: int, behind: int) -> float:
    """One-sided exact sign test: the chance of PCCL being ahead on ``ahead`` or more of the
    ``ahead + behind`` untied seeds if, per seed, either method were as likely to lead."""
    untied = ahead + behind
    return sum(math.comb(untied, k) for k in range(ahead, untied + 1)) / 2 ** untied


def seed_tally(pairs: list[tuple[int, float, float]]) -> str:
    """'ahead on 7, level on 1, behind on 1 of 9 seeds (sign test p = 0.035)': PCCL against
    DDPG, seed by seed (success counts over 100 goals, so 'level' is equal counts). The sign
    test asks only whether PCCL leads more often than chance, not by how much."""
    ahead = sum(round(p * 100) > round(d * 100) for _, d, p in pairs)
    behind = sum(round(p * 100) < round(d * 100) for _, d, p in pairs)
    counts = {"ahead": ahead, "level": len(pairs) - ahead - behind, "behind": behind}
    parts = [f"{word} on {n}" for word, n in counts.items() if n] or ["ahead on 0"]
    tally = ", ".join(parts) + f" of {len(pairs)} seeds"
    if ahead + behind:
        tally += f" (one-sided sign test p = {sign_test_p(ahead, behind):.2g})"
    return tally


def cells_em(cells: dict[str, dict]) -> float:
    """The final precision of a grid's runs (one per grid: its recipe's)."""
    return next(c["e_m"] for c in cells.values() if c["seeds"])
