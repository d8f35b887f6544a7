"""The named recipes: each ablation row is (reward, curriculum, ``--set`` items), the preset
recipes point at rows of their own reward, retired options are found by key, and a recipe
or reward the table lacks is refused by name. (The pinned rows of each recipe revision and
the grids built from them are in test_report_recipes.py.)"""

from __future__ import annotations

import pytest

from pccl_agent.config import RETIRED_OPTIONS, ExperimentConfig
from pccl_agent.research.recipes import (
    ABLATIONS,
    RECIPE_REVISIONS,
    RECIPE_ROWS,
    RECIPES,
    RETIRED_ROWS,
    recipe_sets,
    retired_options_of,
)

SECTIONS = set(ExperimentConfig().to_dict())


def test_every_row_is_a_reward_a_curriculum_and_section_field_items() -> None:
    for name, (reward, curriculum, sets) in ABLATIONS.items():
        assert reward in ("dense", "sparse"), name
        assert curriculum in ("pccl", "adaptive", "none"), name
        assert isinstance(sets, tuple), name
        keys = [item.split("=", 1)[0] for item in sets]
        assert len(set(keys)) == len(keys), f"{name} sets one option twice"
        for item in sets:
            key, sep, value = item.partition("=")
            section, dot, field = key.partition(".")
            assert sep and dot and value and field, f"{name}: '{item}'"
            assert section in SECTIONS, f"{name}: '{item}'"


def test_the_paper_rows_change_nothing() -> None:
    assert ABLATIONS["paper"] == ("dense", "pccl", ())
    assert ABLATIONS["sparse-paper"] == ("sparse", "pccl", ())
    assert recipe_sets("paper", "dense") == recipe_sets("paper", "sparse") == ()


def test_each_preset_recipe_points_at_rows_of_its_own_reward() -> None:
    assert RECIPES[0] == "paper" and set(RECIPES[1:]) == set(RECIPE_ROWS)
    assert set(RECIPE_REVISIONS) == set(RECIPE_ROWS)
    assert all(isinstance(v, int) and v >= 1 for v in RECIPE_REVISIONS.values())
    for recipe, rows in RECIPE_ROWS.items():
        assert set(rows) == {"dense", "sparse"}
        for reward, row in rows.items():
            assert ABLATIONS[row][0] == reward, f"{recipe}/{reward} -> {row}"
            assert row not in RETIRED_ROWS  # a recipe must still run
            assert recipe_sets(recipe, reward) == ABLATIONS[row][2]
            assert recipe_sets(recipe, reward)  # a preset changes something


def test_an_unknown_recipe_or_reward_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"unknown recipe 'fast'; known: \['paper', "):
        recipe_sets("fast", "dense")
    with pytest.raises(ValueError, match="recipe 'precise' has no row for reward 'shaped'"):
        recipe_sets("precise", "shaped")


def test_retired_options_are_found_by_key_whatever_the_value() -> None:
    retired = next(iter(RETIRED_OPTIONS))
    sets = ("task.step_gain=0.25", f"{retired}=0.3", "ddpg.hidden=[256, 256]",
            "train.note=a=b")
    assert retired_options_of(sets) == [retired]
    assert retired_options_of((f"{retired}=x=y",)) == [retired]  # '=' in the value
    assert retired_options_of(()) == []
    assert retired_options_of(("task.action_scale=0.1",)) == []  # a live option


def test_the_retired_rows_are_exactly_those_setting_a_retired_option() -> None:
    assert RETIRED_ROWS  # the table still keeps rows of retired options
    for name, (_, _, sets) in ABLATIONS.items():
        assert (name in RETIRED_ROWS) == bool(retired_options_of(sets)), name
    assert "cubic-action" in RETIRED_ROWS and "paper" not in RETIRED_ROWS
