"""Reacher: one goal after another from wherever the arm is, the same stepping loop as an
evaluation episode, and how each reach ends (reached, out of budget, pre-empted).

On the in-process kinematic arm with an untrained policy (``untrained_run``): an untrained
policy rarely succeeds, so a tiny epsilon makes each reach run its whole budget, and a goal
placed where the arm already is makes one succeed at once."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_agent.serving.reacher import BUDGET_EXHAUSTED, PREEMPTED, REACHED, Reacher
from pccl_agent.task.goals import Goal, GoalSampler
from pccl_agent.training.policy import TrainedPolicy, load_policy
from pccl_agent.training.rollout import run_episode
from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig

KIN = UR5eKinematics()
TINY = 1e-4


@pytest.fixture(scope="module")
def policy(untrained_run: Path) -> TrainedPolicy:
    return load_policy(untrained_run)


class RecordingArm(InProcessArm):
    """The kinematic arm, keeping every increment it was sent and counting resets."""

    def __init__(self) -> None:
        super().__init__(SimConfig(mode="kinematic"), KIN)
        self.sent: list[np.ndarray] = []
        self.resets = 0

    def reset(self):
        self.resets += 1
        return super().reset()

    def step(self, increment: np.ndarray):
        self.sent.append(np.array(increment))
        return super().step(increment)


@pytest.fixture
def arm() -> RecordingArm:
    arm = RecordingArm()
    arm.reset()
    arm.resets = 0
    return arm


def far_goals(n: int, seed: int) -> list[Goal]:
    """Sampler goals at least 0.3 m from the initial tool position."""
    start = KIN.fk(PAPER_INITIAL_POSE).position
    sampler = GoalSampler(kinematics=KIN, seed=seed)
    return [g for g in (sampler.sample() for _ in range(20 * n))
            if np.linalg.norm(g.position - start) > 0.3][:n]


def _seven(goal: Goal) -> np.ndarray:
    return np.concatenate([goal.position, goal.quat_xyzw])


def test_reacher_with_reset_is_an_evaluation_episode(policy: TrainedPolicy,
                                                     arm: RecordingArm) -> None:
    """Same loop as training and evaluation: from the reset pose it gives run_episode's
    steps and errors exactly."""
    reacher = Reacher(policy, arm, reset_each_goal=True)
    for goal in far_goals(3, seed=3):
        ours = reacher.reach(_seven(goal), 0.05)
        ref = run_episode(policy.task, policy.agent, arm, goal, 0.05, explore=False,
                          rng=None, collect=False)
        assert (ours.success, ours.steps) == (ref.success, ref.steps)
        assert ours.position_error == ref.final_pos_err
        assert ours.orientation_error == ref.final_orient_err
        assert ours.outcome == (REACHED if ref.success else BUDGET_EXHAUSTED)
        assert ours.steps == policy.config.task.max_steps or ours.success
        np.testing.assert_allclose(ours.start_state.joint_positions, PAPER_INITIAL_POSE,
                                   atol=1e-12)


def test_reacher_starts_where_the_arm_is(policy: TrainedPolicy, arm: RecordingArm) -> None:
    reacher = Reacher(policy, arm, max_steps=7)
    g1, g2 = far_goals(2, seed=4)
    first = reacher.reach(_seven(g1), TINY)
    assert first.outcome == BUDGET_EXHAUSTED and first.steps == 7 and not first.success
    assert not np.allclose(first.final_state.joint_positions, PAPER_INITIAL_POSE)
    assert arm.resets == 0 and len(arm.sent) == 8 and not np.any(arm.sent[0])
    here = reacher.current_state()  # a zero increment: nothing moves
    np.testing.assert_array_equal(here.joint_positions, first.final_state.joint_positions)
    arm.sent.clear()
    stops = iter([False, False, False, True])  # asked before the first step, then after each
    second = reacher.reach(_seven(g2), TINY, should_stop=lambda: next(stops))
    assert second.outcome == PREEMPTED and second.steps == 3 and not second.success
    assert len(arm.sent) == 4 and not np.any(arm.sent[0])  # the state query, three steps
    np.testing.assert_array_equal(second.start_state.joint_positions,
                                  first.final_state.joint_positions)
    d_pos, d_orient = policy.task.distances(policy.task.pose7(second.final_state), _seven(g2))
    assert (second.position_error, second.orientation_error) == (float(d_pos), float(d_orient))


def test_a_goal_the_arm_is_at_is_reached_in_0_steps(policy: TrainedPolicy,
                                                    arm: RecordingArm) -> None:
    at = Reacher(policy, arm).current_state()
    arm.sent.clear()
    asked: list[int] = []
    done = Reacher(policy, arm).reach(np.concatenate([at.ee_position, at.ee_quat_xyzw]), 1e-9,
                                      should_stop=lambda: bool(asked.append(1)))
    assert (done.outcome, done.success, done.steps) == (REACHED, True, 0)
    assert done.position_error == 0.0 and len(arm.sent) == 1 and asked == []


def test_a_stop_before_the_first_step_sends_only_the_state_query(policy: TrainedPolicy,
                                                                 arm: RecordingArm) -> None:
    (goal,) = far_goals(1, seed=5)
    out = Reacher(policy, arm).reach(_seven(goal), TINY, should_stop=lambda: True)
    assert (out.outcome, out.steps, out.success) == (PREEMPTED, 0, False)
    assert len(arm.sent) == 1 and not np.any(arm.sent[0])
    np.testing.assert_array_equal(out.final_state.joint_positions,
                                  out.start_state.joint_positions)


def test_a_stop_asked_on_the_last_step_changes_nothing(policy: TrainedPolicy,
                                                       arm: RecordingArm) -> None:
    """``should_stop`` is asked before the first step and after every step but the last:
    a reach that used its whole budget ran out of steps, whatever the stop says."""
    (goal,) = far_goals(1, seed=6)
    asked: list[int] = []
    out = Reacher(policy, arm).reach(_seven(goal), TINY, max_steps=3,
                                     should_stop=lambda: bool(asked.append(1)))
    assert out.outcome == BUDGET_EXHAUSTED and out.steps == 3
    assert len(asked) == 3  # before step 1, after steps 1 and 2


def test_the_budget_defaults_to_the_runs_horizon_and_is_checked(policy: TrainedPolicy,
                                                                arm: RecordingArm) -> None:
    assert Reacher(policy, arm).max_steps == policy.config.task.max_steps
    assert Reacher(policy, arm, max_steps=5.0).max_steps == 5
    for bad in (0, -3):
        with pytest.raises(ValueError, match=f"max_steps must be >= 1, got {bad}"):
            Reacher(policy, arm, max_steps=bad)
    reacher = Reacher(policy, arm, max_steps=4)
    with pytest.raises(ValueError, match="max_steps must be >= 1, got 0"):
        reacher.reach(_seven(far_goals(1, seed=7)[0]), 0.05, max_steps=0)
    assert arm.sent == []  # refused before the arm is asked anything
    (goal,) = far_goals(1, seed=8)
    assert reacher.reach(_seven(goal), TINY, max_steps=2).steps == 2  # a per-reach budget
