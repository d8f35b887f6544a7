"""Training goals biased onto the coupling's first branch (train.first_branch_goal_fraction)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_agent.config import ConfigError, ExperimentConfig, TrainConfig
from pccl_agent.task.wrist import on_first_branch


def same_goal(a, b) -> bool:
    return bool(np.array_equal(a.joint_positions, b.joint_positions)
                and np.array_equal(a.quat_xyzw, b.quat_xyzw))


def test_fraction_one_draws_only_first_branch_goals(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, first_branch_goal_fraction=1.0)
    goals = [trainer._training_goal() for _ in range(30)]
    assert all(on_first_branch(g.joint_positions) for g in goals)
    assert all(trainer.goal_sampler.is_valid(g.joint_positions) for g in goals)


def test_a_fraction_mixes_the_two_at_about_that_rate(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, first_branch_goal_fraction=0.3)
    first = [on_first_branch(trainer._training_goal().joint_positions) for _ in range(600)]
    # 0.3 biased + 0.7 * ~0.045 fresh ones that happen to be there: ~0.33, sd ~0.02
    assert 0.25 < np.mean(first) < 0.42


def test_fraction_zero_leaves_the_paper_goal_stream_alone(tmp_path: Path,
                                                          small_trainer) -> None:
    trainer = small_trainer(tmp_path, first_branch_goal_fraction=0.0)
    reference = small_trainer(tmp_path / "ref").goal_sampler
    before = trainer.first_branch_sampler.rng.bit_generator.state
    for _ in range(20):
        assert same_goal(trainer._training_goal(), reference.sample())
    assert trainer.first_branch_sampler.rng.bit_generator.state == before


def test_evaluation_goals_do_not_change(tmp_path: Path, small_trainer) -> None:
    biased = small_trainer(tmp_path, first_branch_goal_fraction=1.0).eval_goals
    plain = small_trainer(tmp_path / "ref").eval_goals
    assert all(same_goal(a, b) for a, b in zip(biased, plain, strict=True))


def test_the_stream_survives_a_checkpoint(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, first_branch_goal_fraction=0.5)
    for _ in range(7):
        trainer._training_goal()
    trainer.save()
    expected = [trainer._training_goal() for _ in range(12)]
    restored = small_trainer(tmp_path, first_branch_goal_fraction=0.5)
    restored.restore()
    again = [restored._training_goal() for _ in range(12)]
    assert all(same_goal(a, b) for a, b in zip(expected, again, strict=True))


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_an_invalid_fraction_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="first_branch_goal_fraction"):
        TrainConfig(first_branch_goal_fraction=bad).validate()


def test_it_needs_the_coupled_goals() -> None:
    cfg = ExperimentConfig()
    cfg.train.first_branch_goal_fraction = 0.2
    cfg.task.wrist_coupling = False
    cfg.goals.wrist_coupling = False
    with pytest.raises(ConfigError, match=r"needs goals\.wrist_coupling"):
        cfg.validate()
