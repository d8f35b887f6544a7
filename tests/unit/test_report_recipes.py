"""Which recipe, and which revision of it, a paper grid of the report trained: a grid of an
earlier revision of a recipe is kept as recorded and said to be one, in its section and in
the headline; grids are ordered by the epochs and revisions in their names."""

from __future__ import annotations

from pathlib import Path

import pytest

from pccl_agent.research.grids import grid_recipe, paper_grid, parse_paper_grid_name
from pccl_agent.research.recipes import RECIPE_REVISIONS, RECIPE_ROWS, RECIPES, recipe_sets
from pccl_agent.research.report import _grid_order, _paper_grid_section, headline
from pccl_agent.research.run_records import DEFAULT_RECORDS
from pccl_agent.research.run_stats import Run, current_recipe, load_runs
from pccl_agent.research.statistics import mean_std

REPO = Path(__file__).resolve().parents[2]

PINNED_ROWS = {("precise", 2): {"dense": "precise-gain-0.25+log-reward+planar-wrist",
                                "sparse": "sparse-precise-gain-0.25+planar-wrist+clip-q"},
               ("any-pose", 2): {
                   "dense": "log-reward+any-pose+arms-10+hidden-256x256+batch-256x32+ik-step"
                            "+gain-1+em-0.01+aim-0.6",
                   "sparse": "sparse-any-pose+arms-10+hidden-256x256+batch-256x32+ik-step"
                             "+gain-1+em-0.01+clip-q+aim-0.6"}}
"""The rows of each recipe's current revision. If this test fails because a recipe's rows
changed, raise its ``RECIPE_REVISIONS`` entry and pin the new rows here: the new revision
then trains (or copies) a grid of its own instead of meeting the old one's records."""


def test_each_recipe_revision_has_its_pinned_rows() -> None:
    assert {(r, RECIPE_REVISIONS[r]): rows for r, rows in RECIPE_ROWS.items()} == PINNED_ROWS


@pytest.mark.parametrize("recipe", RECIPES)
@pytest.mark.parametrize("epochs", [3000, 1500, 300])
def test_a_paper_grid_name_says_its_recipe_revision_and_epochs(recipe: str,
                                                               epochs: int) -> None:
    name = paper_grid(1, epochs, 10, recipe=recipe).name
    assert parse_paper_grid_name(name) == (recipe, RECIPE_REVISIONS.get(recipe, 1), epochs)
    assert grid_recipe(name) == (recipe, False)  # what the code trains now


def test_names_of_earlier_revisions_and_other_grids() -> None:
    assert parse_paper_grid_name("paper-precise-1500ep") == ("precise", 1, 1500)
    assert grid_recipe("paper-precise-1500ep") == ("precise", True)
    assert grid_recipe("paper-2ep") == ("paper", False)  # whatever --set items its runs had
    for other in ("ablations-1500ep", "paper-precise", "paper-precise-v-1500ep", "papers"):
        assert parse_paper_grid_name(other) is None
        assert grid_recipe(other) == (None, False)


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


def test_the_committed_precise_grids_are_told_apart_in_their_sections(tmp_path: Path) -> None:
    records = REPO / DEFAULT_RECORDS
    old, now = "paper-precise-1500ep", "paper-precise-v2-1500ep"
    lines, data = _paper_grid_section(old, load_runs(tmp_path / "none", records / old), tmp_path)
    assert data["earlier_revision"] and data["recipe"] == "precise"
    assert "**An earlier revision of the `precise` recipe**" in "\n".join(lines)
    lines, data = _paper_grid_section(now, load_runs(tmp_path / "none", records / now), tmp_path)
    text = "\n".join(lines)
    assert not data["earlier_revision"] and "earlier revision" not in text
    assert "These are the settings `train --preset precise` trains with." in text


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


def test_grids_are_ordered_paper_first_longest_first_latest_revision_first() -> None:
    names = ["ablations-1500ep", "paper-300ep", "paper-precise-v2-1500ep",
             "paper-precise-1500ep", "paper"]
    ordered = [p.name for p in sorted((Path(n) for n in names), key=_grid_order)]
    # the v2 in a name is not part of its epochs (a digit scan once read it as 21500)
    assert ordered == ["paper", "paper-precise-v2-1500ep", "paper-precise-1500ep",
                       "paper-300ep", "ablations-1500ep"]
