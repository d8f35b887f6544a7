"""The damped-least-squares baseline: its controller, seeds, determinism and CLI errors."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.research import dls_baseline
from pccl_agent.research.dls_baseline import (
    ANY_POSE_ROW,
    ModelPolicy,
    evaluate_seed,
    parse_seeds,
    row_config,
)
from pccl_sim_bridge.kinematics import UR5eKinematics


def test_seed_lists_parse_ranges_and_lists() -> None:
    assert parse_seeds("10-13") == [10, 11, 12, 13]
    assert parse_seeds("0,3,5") == [0, 3, 5]
    assert parse_seeds("2") == [2]
    for bad in ("", "a", "1-", "1-x", "-3"):
        with pytest.raises(ValueError, match="bad seed list"):
            parse_seeds(bad)


def test_the_any_pose_row_frees_all_six_joints() -> None:
    config = row_config(ANY_POSE_ROW, seed=4)
    assert not config.task.wrist_coupling and not config.goals.wrist_coupling
    assert config.train.seed == 4


def test_the_controller_closes_a_small_error_through_the_task() -> None:
    """One step of the controller's action, through the task's own increments, shrinks a
    2 cm / 0.05 rad error on the kinematic model (the action means what the task says)."""
    policy = ModelPolicy(row_config(ANY_POSE_ROW, seed=0), damping=0.05)
    task, kin = policy.task, UR5eKinematics()
    q = np.array([0.4, -1.3, 1.4, -1.6, -1.4, 0.2])
    goal = kin.fk(q + np.array([0.02, -0.02, 0.03, 0.02, -0.03, 0.04]))
    desired7 = np.concatenate([goal.position, goal.quat_xyzw])
    errors = []
    for _ in range(2):
        pose = kin.fk(q)
        tool7 = np.concatenate([pose.position, pose.quat_xyzw])
        errors.append(sum(task.distances(tool7, desired7)))
        state = np.concatenate([task.encode_pose(tool7), q])
        obs = task.observation(state, task.encode_pose(desired7), 0.01)
        q = q + task.action_to_increment(policy.agent.act(obs), q, tool7, desired7)
    assert errors[1] < 0.8 * errors[0]


def test_a_seed_is_deterministic_and_its_ladder_monotone() -> None:
    first = evaluate_seed(ANY_POSE_ROW, 0, episodes=4, damping=0.05, ladder=[0.01, 0.1])
    again = evaluate_seed(ANY_POSE_ROW, 0, episodes=4, damping=0.05, ladder=[0.01, 0.1])
    assert first == again
    kin = first["kinematic"]
    assert kin[0]["successes"] <= kin[1]["successes"]  # reached at 1 cm: reached at 10 cm
    assert set(first) == {"kinematic", "standin"}


def test_bad_arguments_exit_with_the_usage_code(capsys: pytest.CaptureFixture) -> None:
    assert dls_baseline.main(["--seeds", "x"]) == 2
    assert "bad seed list" in capsys.readouterr().err
    assert dls_baseline.main(["--row", "no-such-row"]) == 2
    assert "unknown row" in capsys.readouterr().err


def test_the_ik_controller_reaches_every_goal_on_the_kinematic_arm() -> None:
    """The closed-form reference solves every any-pose goal it is given (the damped step
    stalls on about a fifth of them)."""
    out = evaluate_seed(ANY_POSE_ROW, 0, episodes=6, damping=0.05, ladder=[0.01],
                        controller="ik")
    assert out["kinematic"][0]["successes"] == 6


def test_an_unknown_controller_is_refused() -> None:
    with pytest.raises(ValueError, match="controller must be one of"):
        ModelPolicy(row_config(ANY_POSE_ROW, seed=0), damping=0.05, controller="rrt")


def test_an_aim_below_one_stops_later_and_is_judged_at_epsilon() -> None:
    """At aim 0.5 a reach for 10 cm stops only on a reading within 5 cm and is still judged
    at 10 cm: a smaller median error, more steps."""
    full = evaluate_seed(ANY_POSE_ROW, 0, episodes=4, damping=0.05, ladder=[0.1],
                         controller="ik")["kinematic"][0]
    half = evaluate_seed(ANY_POSE_ROW, 0, episodes=4, damping=0.05, ladder=[0.1],
                         controller="ik", aim_fraction=0.5)["kinematic"][0]
    assert half["epsilon"] == full["epsilon"] == 0.1
    assert half["median_pos_err"] < full["median_pos_err"]
    assert half["mean_steps_to_success"] > full["mean_steps_to_success"]
    with pytest.raises(ValueError, match="aim_fraction"):
        evaluate_seed(ANY_POSE_ROW, 0, episodes=1, damping=0.05, ladder=[0.1],
                      aim_fraction=1.5)
    assert dls_baseline.main(["--aim-fraction", "0"]) == 2
