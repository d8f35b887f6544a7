"""Grid specs: run names, the train arguments a spec makes, and the two grids' contents."""

from __future__ import annotations

from pathlib import Path

import pytest

from pccl_agent.apps.train import build_parser, resolve_config
from pccl_agent.config import PAPER_EPOCHS
from pccl_agent.research.grids import (
    METHODS,
    RESUME_SETS,
    REWARDS,
    RunSpec,
    ablation_grid,
    paper_grid,
)
from pccl_agent.research.recipes import ABLATIONS, RETIRED_ROWS


def config_of(spec: RunSpec, tmp_path: Path):
    return resolve_config(build_parser().parse_args(spec.train_args(tmp_path / spec.name)))


def test_a_run_is_named_by_its_group_and_seed() -> None:
    assert RunSpec("dense/pccl", "dense", "pccl", 3, 10, 5).name == "dense-pccl-s3"
    assert RunSpec("some-row", "dense", "pccl", 0, 10, 5).name == "some-row-s0"


def test_train_args_are_the_paper_recipe_under_the_specs_own_sets(tmp_path: Path) -> None:
    """The spec's sets come after the resume sets and win; the decay is scaled to the run's
    length; the rest is the paper's recipe whatever train's default preset is."""
    spec = RunSpec("row", "dense", "pccl", 2, 600, 20,
                   ("train.checkpoint_every=7", "ddpg.batch_size=32"))
    args = spec.train_args(tmp_path / "run")
    sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    assert sets == [*RESUME_SETS, "train.checkpoint_every=7", "ddpg.batch_size=32"]
    config = config_of(spec, tmp_path)
    assert config.train.checkpoint_every == 7 and config.ddpg.batch_size == 32
    assert config.train.persist_replay and config.train.transport == "inproc"
    assert (config.train.seed, config.train.epochs, config.train.eval_every) == (2, 600, 20)
    assert config.curriculum.decay_epochs == 200  # the paper's 1000 of 3000, scaled
    assert config.task.step_scaling == "fixed"  # the paper's, not the precise preset's


def test_the_paper_grid_crosses_reward_method_and_seeds_seed_major() -> None:
    grid = paper_grid(seeds=3, epochs=PAPER_EPOCHS, eval_every=100)
    assert grid.name == "paper"
    assert len(grid.specs) == 3 * len(REWARDS) * len(METHODS)
    assert [s.seed for s in grid.specs[:4]] == [0, 0, 0, 0]  # every cell at seed 0 first
    assert len({s.name for s in grid.specs}) == len(grid.specs)
    assert {s.curriculum for s in grid.specs} == set(METHODS.values())


def test_a_shortened_or_other_recipe_grid_has_its_own_name() -> None:
    assert paper_grid(1, 150, 10).name == "paper-150ep"
    precise = paper_grid(1, 1500, 50, recipe="precise")
    assert precise.name.startswith("paper-precise-") and precise.name.endswith("-1500ep")
    assert all(s.sets for s in precise.specs)  # every run carries the recipe's sets


def test_the_ablation_grid_runs_the_named_rows_on_the_same_seeds() -> None:
    names = list(ABLATIONS)[:2]
    grid = ablation_grid(seeds=2, epochs=300, eval_every=10, names=names)
    assert grid.name == "ablations-300ep"
    assert [(s.group, s.seed) for s in grid.specs] == [(n, k) for n in names for k in (0, 1)]
    assert all(s.sets == ABLATIONS[s.group][2] for s in grid.specs)
    every = ablation_grid(seeds=1, epochs=300, eval_every=10)
    assert {s.group for s in every.specs} == set(ABLATIONS) - set(RETIRED_ROWS)


def test_unknown_and_retired_rows_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="unknown ablation"):
        ablation_grid(1, 300, 10, names=["no-such-row"])
    assert RETIRED_ROWS, "the committed results hold rows of retired options"
    with pytest.raises(ValueError, match="no longer has"):
        ablation_grid(1, 300, 10, names=[sorted(RETIRED_ROWS)[0]])
