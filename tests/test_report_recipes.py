"""Which recipe a paper grid of the report trained with, as the code defines it now: a grid
of an earlier revision of a recipe is kept as recorded and said to be one, in its section
and in the headline, and grids are ordered by the epochs in their names."""

from __future__ import annotations

from pathlib import Path

from pccl_agent.experiments import paper_grid
from pccl_agent.recipes import RECIPE_ROWS, recipe_sets
from pccl_agent.report import _grid_order, headline
from pccl_agent.run_stats import Run, current_recipe, mean_std


def grid_runs(sets_for: dict[str, tuple[str, ...]]) -> list[Run]:
    """One run per reward and method, each with ``sets_for[reward]`` as its --set items."""
    return [Run(Path(f"{reward}-{method}-s0"), f"{reward}/{method}", reward, 0, {},
                {"spec": {"sets": list(sets_for[reward]), "curriculum": curriculum}})
            for reward in ("dense", "sparse")
            for method, curriculum in (("ddpg", "none"), ("pccl", "pccl"))]


def test_a_grid_is_the_recipe_whose_sets_every_run_has() -> None:
    assert current_recipe(grid_runs({"dense": (), "sparse": ()})) == "paper"
    precise = {reward: recipe_sets("precise", reward) for reward in ("dense", "sparse")}
    assert current_recipe(grid_runs(precise)) == "precise"
    # the precise grid's revision 1: the sparse row without the bounded TD target
    assert "ddpg.clip_target_q=true" in precise["sparse"]
    revision_1 = {**precise, "sparse": tuple(s for s in precise["sparse"]
                                             if s != "ddpg.clip_target_q=true")}
    assert current_recipe(grid_runs(revision_1)) is None
    # a grid mixing two recipes is no recipe either
    assert current_recipe(grid_runs({"dense": precise["dense"], "sparse": ()})) is None
    assert set(RECIPE_ROWS) == {"precise"}


def test_the_headline_says_a_grid_is_an_earlier_revision() -> None:
    def cell(success: float) -> dict:
        return {"seeds": [0], "e_m": 0.02, "final_eval_success": mean_std([success]),
                "env_steps": mean_std([100.0])}

    cells = {"sparse/ddpg": cell(0.5), "sparse/pccl": cell(0.7)}
    (now,) = headline("paper-precise-v2-1500ep", cells)
    old = headline("paper-precise-1500ep", cells, earlier_revision=True)
    assert "earlier revision" not in now and "PCCL 0.70" in now
    # one line naming it, none of its numbers: the short version is what the code trains now
    assert old == ["- `paper-precise-1500ep`: an earlier revision of its recipe, kept as it "
                   "was recorded (its section below)."]


def test_grids_are_ordered_paper_first_longest_first_by_the_epochs_in_the_name() -> None:
    names = ["ablations-1500ep", "paper-300ep", "paper-precise-v2-1500ep",
             "paper-precise-1500ep", "paper"]
    ordered = [p.name for p in sorted((Path(n) for n in names), key=_grid_order)]
    # the v2 in a name is not part of its epochs (it once read as 21500); the latest
    # revision of a recipe comes before its earlier ones
    assert ordered == ["paper", "paper-precise-v2-1500ep", "paper-precise-1500ep",
                       "paper-300ep", "ablations-1500ep"]
    assert paper_grid(1, 1500, 50, recipe="precise").name == "paper-precise-v2-1500ep"
