"""task.aim_fraction: a reach for epsilon asks the policy for aim_fraction x epsilon (its
input and the stop test) and is judged at epsilon, in evaluation and in serving.

A policy that never moves (its actions are zeros) and a goal a few millimetres from where
the arm is make each case exact: the reading is inside epsilon but outside a tight aim, so
only the aim decides whether the reach stops at once or runs its whole budget."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pccl_agent.apps import evaluate
from pccl_agent.apps.evaluate import evaluate_policy
from pccl_agent.serving.reacher import BUDGET_EXHAUSTED, REACHED, Reacher
from pccl_agent.task.goals import Goal
from pccl_agent.task.reach import ReachTask, TaskConfig
from pccl_agent.training.policy import TrainedPolicy, load_policy
from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig

KIN = UR5eKinematics()
OFFSET = 0.003  # m: the goal's distance from the initial tool position
EPSILON = 0.01


class StillAgent:
    """An agent whose every action is zero: the arm stays where it is."""

    def act(self, obs: np.ndarray, explore: bool = False, rng=None) -> np.ndarray:
        return np.zeros((*obs.shape[:-1], 6))


@pytest.fixture
def still_policy(untrained_run: Path) -> TrainedPolicy:
    policy = load_policy(untrained_run)
    policy.agent = StillAgent()
    return policy


def near_goal() -> Goal:
    """The initial tool pose moved OFFSET along x: inside EPSILON, outside half of it (its
    joint angles are the start's: nothing here reads them)."""
    start = KIN.fk(PAPER_INITIAL_POSE)
    return Goal(joint_positions=np.asarray(PAPER_INITIAL_POSE, dtype=np.float64),
                position=start.position + np.array([OFFSET, 0.0, 0.0]),
                quat_xyzw=start.quat_xyzw)


def seven(goal: Goal) -> np.ndarray:
    return np.concatenate([goal.position, goal.quat_xyzw])


def kinematic_arm() -> InProcessArm:
    arm = InProcessArm(SimConfig(mode="kinematic"), KIN)
    arm.reset()
    return arm


@pytest.mark.parametrize("fraction", [0.0, -0.5, 1.01, math.nan, math.inf])
def test_an_aim_fraction_outside_zero_one_is_refused(fraction: float) -> None:
    with pytest.raises(ValueError, match="aim_fraction"):
        TaskConfig(aim_fraction=fraction).validate()


def test_the_aim_is_the_fraction_of_epsilon() -> None:
    assert ReachTask(TaskConfig(aim_fraction=0.6)).aim(0.01) == pytest.approx(0.006)
    assert ReachTask().aim(0.02) == 0.02  # the paper's rule: stop at epsilon


def test_a_reading_inside_the_aim_is_reached_at_once(still_policy: TrainedPolicy) -> None:
    outcome = Reacher(still_policy, kinematic_arm()).reach(seven(near_goal()), EPSILON)
    assert (outcome.outcome, outcome.success, outcome.steps) == (REACHED, True, 0)


def test_a_reading_inside_epsilon_but_outside_the_aim_keeps_stepping(
        still_policy: TrainedPolicy) -> None:
    """Aim 0.2 x 1 cm = 2 mm: the still arm never gets there, so the reach runs its whole
    budget; it ends 3 mm from the goal, inside epsilon, so it is reported reached."""
    still_policy.config.task.aim_fraction = 0.2
    outcome = Reacher(still_policy, kinematic_arm(), max_steps=4).reach(seven(near_goal()),
                                                                        EPSILON)
    assert (outcome.outcome, outcome.success, outcome.steps) == (REACHED, True, 4)
    assert outcome.position_error == pytest.approx(OFFSET, abs=1e-9)


def test_a_reach_out_of_budget_outside_epsilon_is_not_reached(
        still_policy: TrainedPolicy) -> None:
    still_policy.config.task.aim_fraction = 0.2
    outcome = Reacher(still_policy, kinematic_arm(), max_steps=3).reach(seven(near_goal()),
                                                                        0.002)
    assert (outcome.outcome, outcome.success, outcome.steps) == (BUDGET_EXHAUSTED, False, 3)


def test_evaluation_stops_at_the_aim_and_judges_at_epsilon(
        still_policy: TrainedPolicy) -> None:
    """Aim 1: the first step's reading is inside 1 cm and the episode ends there. Aim 0.2:
    the episode runs the task's whole horizon and still counts, judged at 1 cm; at 2 mm
    it fails."""
    goals = [near_goal()]
    (at_epsilon,) = evaluate_policy(still_policy, goals, kinematic_arm(), [EPSILON])
    assert (at_epsilon.success_rate, at_epsilon.mean_steps_to_success) == (1.0, 1)
    still_policy.config.task.aim_fraction = 0.2
    tight, loose = evaluate_policy(still_policy, goals, kinematic_arm(), [0.002, EPSILON])
    assert tight.success_rate == 0.0
    assert loose.success_rate == 1.0
    assert loose.mean_steps_to_success == still_policy.config.task.max_steps


def test_evaluate_refuses_a_bad_aim_fraction(untrained_run: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert evaluate.main(["--checkpoint", str(untrained_run), "--aim-fraction", "1.5"]) == 2
    assert "--aim-fraction must be in (0, 1]" in capsys.readouterr().err


def test_evaluate_records_the_aim_it_used(untrained_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    assert evaluate.main(["--checkpoint", str(untrained_run), "--episodes", "2",
                          "--ladder", "", "--aim-fraction", "0.5", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["aim_fraction"] == 0.5
