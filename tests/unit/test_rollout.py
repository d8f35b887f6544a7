"""The one stepping loop (reach_steps), the joint-space approach to a start pose
(move_to_joints) and an episode with its transitions (run_episode), on a scripted arm:
which step succeeds is set by the script, so each boundary is exact."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pccl_agent.task.goals import Goal
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.rollout import (
    move_to_joints,
    reach_steps,
    replay_fields,
    run_episode,
)
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import PAPER_INITIAL_POSE

TASK = ReachTask()
GOAL7 = np.array([0.3, 0.2, 0.4, 1.0, 0.0, 0.0, 0.0])
FAR7 = np.array([-0.3, -0.2, 0.6, 0.0, 0.0, 0.0, 1.0])


def _state(pose7: np.ndarray, q: np.ndarray, stamp: int) -> ArmState:
    return ArmState(np.asarray(q, dtype=np.float64), pose7[:3].copy(), pose7[3:].copy(), stamp)


class ScriptedArm:
    """Joints move by the commanded increment; the tool is at the goal from step
    ``reach_at`` on (never if None), far from it before."""

    def __init__(self, reach_at: int | None, lag: float = 0.0) -> None:
        self.reach_at = reach_at
        self.lag = lag  # the fraction of each increment the joints fall short by
        self.increments: list[np.ndarray] = []
        self.resets = 0
        self.q = np.array(PAPER_INITIAL_POSE)

    def reset(self) -> ArmState:
        self.resets += 1
        self.increments.clear()
        self.q = np.array(PAPER_INITIAL_POSE)
        return _state(FAR7, self.q, 0)

    def step(self, increment: np.ndarray) -> ArmState:
        self.increments.append(np.array(increment))
        self.q = self.q + (1.0 - self.lag) * np.asarray(increment)
        n = len(self.increments)
        at_goal = self.reach_at is not None and n >= self.reach_at
        return _state(GOAL7 if at_goal else FAR7, self.q, n)


def _const_act(value: float = 0.5):
    calls: list[np.ndarray] = []

    def act(obs: np.ndarray) -> np.ndarray:
        calls.append(obs)
        return np.full(TASK.act_dim, value)

    return act, calls


def test_reach_steps_ends_with_the_first_success() -> None:
    arm = ScriptedArm(reach_at=3)
    act, calls = _const_act()
    records = list(reach_steps(TASK, act, arm, arm.reset(), GOAL7, 0.01, max_steps=10))
    assert [r.success for r in records] == [False, False, True]
    assert len(arm.increments) == 3 and len(calls) == 3
    assert records[-1].reward == 1.0 and records[0].reward < 0  # dense penalty before


def test_reach_steps_stops_at_the_budget_without_success() -> None:
    arm = ScriptedArm(reach_at=None)
    act, _ = _const_act()
    records = list(reach_steps(TASK, act, arm, arm.reset(), GOAL7, 0.01, max_steps=4))
    assert len(records) == 4 and not any(r.success for r in records)
    assert list(reach_steps(TASK, act, arm, arm.reset(), GOAL7, 0.01, max_steps=0)) == []
    assert arm.increments == []


def test_a_consumer_that_stops_early_stops_the_arm_there() -> None:
    """Serving pre-empts a goal by not asking for the next record: no command is sent."""
    arm = ScriptedArm(reach_at=None)
    act, _ = _const_act()
    steps = reach_steps(TASK, act, arm, arm.reset(), GOAL7, 0.01, max_steps=50)
    assert arm.increments == []  # a generator: nothing happens until asked
    next(steps)
    next(steps)
    assert len(arm.increments) == 2


def test_each_step_starts_where_the_last_ended() -> None:
    arm = ScriptedArm(reach_at=None)
    act, calls = _const_act(0.3)
    start = arm.reset()
    records = list(reach_steps(TASK, act, arm, start, GOAL7, 0.05, max_steps=3))
    np.testing.assert_array_equal(records[0].state_vec, TASK.state_vector(start))
    for before, after in itertools.pairwise(records):
        np.testing.assert_array_equal(after.state_vec, before.next_vec)
    for rec, obs in zip(records, calls, strict=True):
        np.testing.assert_array_equal(
            obs, TASK.observation(rec.state_vec, TASK.encode_pose(GOAL7), 0.05))
        np.testing.assert_array_equal(rec.achieved7, TASK.pose7(rec.next_state))
    expected = TASK.action_to_increment(np.full(6, 0.3), start.joint_positions,
                                        TASK.pose7(start), GOAL7)
    np.testing.assert_array_equal(arm.increments[0], expected)


@pytest.mark.parametrize(("gap", "max_step", "moves"), [
    (0.0, 0.1, 0), (0.1, 0.1, 1), (0.3, 0.1, 3), (0.30001, 0.1, 4), (0.05, 0.1, 1)])
def test_move_to_joints_takes_the_moves_the_largest_gap_needs(gap: float, max_step: float,
                                                              moves: int) -> None:
    arm = ScriptedArm(reach_at=None)
    start = arm.reset()
    target = start.joint_positions + np.array([gap, -gap / 2, 0, 0, 0, 0])
    end = move_to_joints(arm, start, target, max_step)
    assert len(arm.increments) == moves
    assert all(np.max(np.abs(inc)) <= max_step + 1e-15 for inc in arm.increments)
    np.testing.assert_allclose(end.joint_positions, target, atol=1e-12)


def test_move_to_joints_on_a_lagging_arm_still_stops_after_the_planned_moves() -> None:
    arm = ScriptedArm(reach_at=None, lag=0.5)
    start = arm.reset()
    target = start.joint_positions + 0.4
    end = move_to_joints(arm, start, target, 0.1)
    assert len(arm.increments) == 4  # ceil(0.4 / 0.1), however far it got
    assert np.all(end.joint_positions < target)


class ConstAgent:
    def __init__(self) -> None:
        self.explore_flags: list[bool] = []

    def act(self, obs: np.ndarray, explore: bool = False, rng=None) -> np.ndarray:
        self.explore_flags.append(explore)
        return np.full(TASK.act_dim, 0.2)


GOAL = Goal(np.array(PAPER_INITIAL_POSE), GOAL7[:3], GOAL7[3:])


def test_an_episode_collects_one_transition_per_step_in_the_replay_layout() -> None:
    arm = ScriptedArm(reach_at=4)
    agent = ConstAgent()
    result = run_episode(TASK, agent, arm, GOAL, 0.02, explore=True,
                         rng=np.random.default_rng(0), collect=True)
    assert (result.success, result.steps) == (True, 4)
    assert result.final_pos_err == 0.0 and result.final_orient_err == pytest.approx(0, abs=1e-7)
    assert agent.explore_flags == [True] * 4
    fields = replay_fields(TASK)
    assert set(result.transitions) == set(fields)
    for key, shape in fields.items():
        assert result.transitions[key].shape == (4, *shape), key
    np.testing.assert_array_equal(result.transitions["done"], [0, 0, 0, 1])
    np.testing.assert_array_equal(result.transitions["epsilon"], [0.02] * 4)
    np.testing.assert_array_equal(result.transitions["desired"][0], GOAL7)
    np.testing.assert_array_equal(result.transitions["state"][1],
                                  result.transitions["next_state"][0])


def test_an_episode_without_collecting_keeps_no_transitions_and_reports_errors() -> None:
    arm = ScriptedArm(reach_at=None)
    result = run_episode(TASK, ConstAgent(), arm, GOAL, 0.02, explore=False, rng=None,
                         collect=False)
    assert (result.success, result.steps, result.transitions) == (
        False, TASK.config.max_steps, {})
    d_pos, _ = TASK.distances(FAR7, GOAL7)
    assert result.final_pos_err == pytest.approx(float(d_pos))


def test_the_moves_to_a_start_pose_are_not_part_of_the_episode() -> None:
    arm = ScriptedArm(reach_at=None)
    start = np.array(PAPER_INITIAL_POSE) + 3 * TASK.config.action_scale
    result = run_episode(TASK, ConstAgent(), arm, GOAL, 0.02, explore=False, rng=None,
                         collect=True, start_joints=start)
    assert arm.resets == 1
    assert len(arm.increments) == 3 + result.steps
    np.testing.assert_allclose(result.transitions["state"][0][-6:], start, atol=1e-12)


def test_replay_fields_follow_the_task_encoding() -> None:
    quat = ReachTask(type(TASK.config)(encoding="quat"))
    assert replay_fields(quat)["state"] == (quat.state_dim,) == (13,)
    assert replay_fields(TASK)["goal"] == (6,) and replay_fields(TASK)["reward"] == ()
