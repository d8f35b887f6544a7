"""Random start poses for training episodes (``train.random_start_fraction``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pccl_agent.config import TrainConfig
from pccl_agent.training.rollout import move_to_joints
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import PAPER_INITIAL_POSE, POSITION_LIMITS
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.simulator import SimConfig

MAX_STEP = math.pi / 6


class RecordingArm:
    """Wraps an arm and records every increment it is sent."""

    def __init__(self, arm, lag: float = 1.0) -> None:
        self.arm = arm
        self.lag = lag  # share of each increment the arm actually moves (1 = exact)
        self.increments: list[np.ndarray] = []

    def reset(self) -> ArmState:
        return self.arm.reset()

    def step(self, increment: np.ndarray) -> ArmState:
        self.increments.append(np.array(increment))
        return self.arm.step(self.lag * np.asarray(increment))


def test_move_to_joints_reaches_the_target_in_few_moves_within_the_step_limit() -> None:
    arm = RecordingArm(InProcessArm(SimConfig(mode="kinematic")))
    start = arm.reset()
    target = np.array([2.0, -2.5, 1.2, -0.4, 0.3, -3.0])
    end = move_to_joints(arm, start, target, MAX_STEP)
    np.testing.assert_allclose(end.joint_positions, target, atol=1e-9)
    gap = np.max(np.abs(target - start.joint_positions))
    assert len(arm.increments) == math.ceil(gap / MAX_STEP)
    assert max(np.max(np.abs(i)) for i in arm.increments) <= MAX_STEP + 1e-12


def test_move_to_joints_stops_after_its_planned_moves_when_the_arm_lags() -> None:
    arm = RecordingArm(InProcessArm(SimConfig(mode="kinematic")), lag=0.5)  # half way only
    start = arm.reset()
    target = start.joint_positions + np.array([1.0, 0, 0, 0, 0, 0])
    end = move_to_joints(arm, start, target, MAX_STEP)
    assert len(arm.increments) == math.ceil(1.0 / MAX_STEP)
    assert not np.allclose(end.joint_positions, target)


def test_move_to_joints_at_the_target_sends_nothing() -> None:
    arm = RecordingArm(InProcessArm(SimConfig(mode="kinematic")))
    start = arm.reset()
    assert move_to_joints(arm, start, start.joint_positions, MAX_STEP) is start
    assert arm.increments == []


def test_random_starts_begin_episodes_at_sampled_reachable_poses(tmp_path: Path,
                                                                 small_trainer) -> None:
    trainer = small_trainer(tmp_path, random_start_fraction=1.0)
    starts = [trainer._start_joints() for _ in range(20)]
    assert all(s is not None for s in starts)
    starts_arr = np.array(starts)
    assert np.all(starts_arr >= POSITION_LIMITS[:, 0])
    assert np.all(starts_arr <= POSITION_LIMITS[:, 1])
    assert len({tuple(s) for s in starts_arr.round(6)}) == 20
    result = trainer.run_episode(trainer.goal_sampler.sample(), 0.1, explore=True,
                                 collect=True, start_joints=starts[0])
    first_joints = result.transitions["state"][0, trainer.task.goal_dim:]
    np.testing.assert_allclose(first_joints, starts[0], atol=1e-9)  # kinematic arm: exact


def test_a_fraction_between_zero_and_one_mixes_start_poses(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, random_start_fraction=0.5)
    drawn = [trainer._start_joints() is not None for _ in range(400)]
    assert 0.4 < np.mean(drawn) < 0.6


def test_fraction_zero_keeps_the_papers_start_and_draws_nothing(tmp_path: Path,
                                                                small_trainer) -> None:
    trainer = small_trainer(tmp_path, random_start_fraction=0.0)
    before = trainer.start_sampler.rng.bit_generator.state
    assert all(trainer._start_joints() is None for _ in range(10))
    assert trainer.start_sampler.rng.bit_generator.state == before
    result = trainer.run_episode(trainer.goal_sampler.sample(), 0.1, explore=True,
                                 collect=True)
    first_joints = result.transitions["state"][0, trainer.task.goal_dim:]
    np.testing.assert_allclose(first_joints, PAPER_INITIAL_POSE, atol=1e-9)


def test_evaluation_always_starts_at_the_initial_pose(tmp_path: Path, monkeypatch,
                                                      small_trainer) -> None:
    import pccl_agent.training.rollout as rollout

    trainer = small_trainer(tmp_path, random_start_fraction=1.0)
    moves: list[np.ndarray] = []
    real_move = rollout.move_to_joints

    def counting_move(arm, state, target, max_step):
        moves.append(target)
        return real_move(arm, state, target, max_step)

    monkeypatch.setattr(rollout, "move_to_joints", counting_move)
    trainer.evaluate(epsilon=0.1)
    assert moves == []
    trainer.train_epoch(0)  # the positive control: training does move to random starts
    assert len(moves) == trainer.config.train.episodes_per_epoch


def test_random_start_stream_survives_a_checkpoint(tmp_path: Path, small_trainer) -> None:
    trainer = small_trainer(tmp_path, random_start_fraction=0.5)
    trainer._start_joints()
    trainer.save()
    expected = [trainer._start_joints() for _ in range(5)]
    restored = small_trainer(tmp_path, random_start_fraction=0.5)
    restored.restore()
    again = [restored._start_joints() for _ in range(5)]
    for a, b in zip(expected, again, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_an_invalid_fraction_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="random_start_fraction"):
        TrainConfig(random_start_fraction=bad).validate()
