"""Retrying failed training goals (``train.retry_failed_goal_fraction``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_agent.config import TrainConfig
from pccl_agent.training.trainer import RETRY_CAPACITY


def same_goal(a, b) -> bool:
    return bool(np.array_equal(a.joint_positions, b.joint_positions)
                and np.array_equal(a.position, b.position))


def test_a_failed_goal_is_retried_and_leaves_the_list(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, retry_failed_goal_fraction=1.0)
    first = trainer._training_goal()  # nothing failed yet: a fresh goal
    trainer._remember_failure(first, success=False)
    assert len(trainer.failed_goals) == 1
    again = trainer._training_goal()
    assert same_goal(again, first) and trainer.failed_goals == []
    trainer._remember_failure(again, success=True)  # reached this time: gone for good
    assert trainer.failed_goals == []


def test_an_untrained_policy_retries_the_goals_it_failed(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, retry_failed_goal_fraction=0.5)
    trainer.train_epoch(0)  # at e_0 = 0.15 an untrained policy fails most of its goals
    failed = list(trainer.failed_goals)
    assert failed
    drawn = [trainer._training_goal() for _ in range(200)]
    for goal in failed:  # each one retried exactly once (nothing new failed meanwhile)
        assert sum(same_goal(goal, g) for g in drawn) == 1
    assert trainer.failed_goals == []
    retries = sum(any(same_goal(g, f) for f in failed) for g in drawn)
    assert retries == len(failed) and len(drawn) - retries > 100  # the rest: fresh goals


def test_the_list_keeps_the_newest_failures(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, retry_failed_goal_fraction=0.5)
    goals = [trainer.goal_sampler.sample() for _ in range(RETRY_CAPACITY + 5)]
    for goal in goals:
        trainer._remember_failure(goal, success=False)
    assert len(trainer.failed_goals) == RETRY_CAPACITY
    assert same_goal(trainer.failed_goals[0], goals[5])
    assert same_goal(trainer.failed_goals[-1], goals[-1])


def test_fraction_zero_draws_fresh_goals_only_and_remembers_nothing(tmp_path: Path,
                                                                    small_trainer) -> None:
    trainer = small_trainer(tmp_path, retry_failed_goal_fraction=0.0)
    reference = small_trainer(tmp_path / "ref", retry_failed_goal_fraction=0.0).goal_sampler
    before = trainer.retry_rng.bit_generator.state
    for _ in range(5):
        goal = trainer._training_goal()
        assert same_goal(goal, reference.sample())
        trainer._remember_failure(goal, success=False)
    assert trainer.failed_goals == []
    assert trainer.retry_rng.bit_generator.state == before


def test_failed_goals_and_their_stream_survive_a_checkpoint(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, retry_failed_goal_fraction=0.7)
    for _ in range(4):
        trainer._remember_failure(trainer.goal_sampler.sample(), success=False)
    trainer.save()
    expected = [trainer._training_goal() for _ in range(6)]
    restored = small_trainer(tmp_path, retry_failed_goal_fraction=0.7)
    restored.restore()
    assert len(restored.failed_goals) == 4
    again = [restored._training_goal() for _ in range(6)]
    for a, b in zip(expected, again, strict=True):
        assert same_goal(a, b)
        np.testing.assert_array_equal(a.quat_xyzw, b.quat_xyzw)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_an_invalid_fraction_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="retry_failed_goal_fraction"):
        TrainConfig(retry_failed_goal_fraction=bad).validate()
