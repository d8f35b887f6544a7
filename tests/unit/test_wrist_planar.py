"""The 'planar' wrist coupling: wrist_1 = -shoulder_lift - elbow everywhere.

The paper's equation has a first branch (|pi/2 + shoulder_lift| + elbow >= pi) where
wrist_1 jumps; the planar rule is its other branch everywhere, so the tool orientation
does not depend on shoulder_lift and elbow at all (the roll the paper means to fix stays
fixed). These tests check the rule itself, that goals, increments and configs agree on
it, and that the paper's rule stays the default.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_agent.config import ConfigError, ExperimentConfig
from pccl_agent.envs.gym_env import PcclReachEnv
from pccl_agent.task.goals import (
    DEFAULT_SAMPLING_LOWER,
    DEFAULT_SAMPLING_UPPER,
    GoalSampler,
    GoalSamplerConfig,
)
from pccl_agent.task.reach import ReachTask, TaskConfig
from pccl_agent.task.wrist import (
    couple_wrist,
    coupled_wrist_1,
    on_first_branch,
    paper_wrist_1,
    planar_wrist_1,
)
from pccl_msgs_py.contract import MAX_STEP_RAD, PAPER_INITIAL_POSE, POSITION_LIMITS
from pccl_sim_bridge.kinematics import UR5eKinematics

PI = math.pi


def test_planar_rule_keeps_the_three_parallel_joints_summing_to_zero() -> None:
    assert planar_wrist_1(-1.0, 0.5) == pytest.approx(0.5, abs=1e-15)
    assert isinstance(planar_wrist_1(-1.0, 0.5), float)
    lift = np.array([-PI / 2, 0.0, -PI, -0.5])
    elbow = np.array([0.0, 2.0, 1.6, 2.5])  # the last three are on the paper's first branch
    out = planar_wrist_1(lift, elbow)
    np.testing.assert_allclose(lift + elbow + out, 0.0, atol=1e-15)
    # Off the first branch both rules agree; on it, the paper's jumps.
    paper = paper_wrist_1(lift, elbow)
    assert paper[0] == pytest.approx(out[0], abs=1e-15)
    assert np.all(np.abs(paper[1:] - out[1:]) > 0.4)


def test_coupled_wrist_1_dispatches_and_refuses_unknown_rules() -> None:
    assert coupled_wrist_1(0.0, 2.0, "paper") == pytest.approx(-PI)
    assert coupled_wrist_1(0.0, 2.0, "planar") == pytest.approx(-2.0)
    with pytest.raises(ValueError, match=r"paper.*planar"):
        coupled_wrist_1(0.0, 2.0, "curvy")


def test_planar_tool_orientation_ignores_shoulder_lift_and_elbow() -> None:
    """The physical claim: with the planar rule the tool's orientation depends only on
    shoulder_pan, wrist_2 and wrist_3 (joints 2-4 are parallel), on either side of the
    paper's branch boundary; the paper's rule turns the tool when it changes branch."""
    kinematics = UR5eKinematics()
    rng = np.random.default_rng(3)
    q = rng.uniform(DEFAULT_SAMPLING_LOWER, DEFAULT_SAMPLING_UPPER, (200, 6))
    reference = couple_wrist(np.array(PAPER_INITIAL_POSE) * np.ones((200, 1)), rule="planar")
    reference[:, [0, 4, 5]] = q[:, [0, 4, 5]]  # same pan and wrists, initial lift/elbow
    varied = reference.copy()
    varied[:, [1, 2]] = q[:, [1, 2]]
    for rule in ("planar", "paper"):
        _, quat_ref = kinematics.fk_batch(couple_wrist(reference, rule=rule))
        _, quat_var = kinematics.fk_batch(couple_wrist(varied, rule=rule))
        dot = np.clip(np.abs(np.sum(quat_ref * quat_var, axis=1)), 0.0, 1.0)
        angle = 2.0 * np.arccos(dot)  # rotation angle between the two tool orientations
        first = on_first_branch(couple_wrist(varied, rule=rule))
        assert first.any()  # the draw covers the paper's first branch
        if rule == "planar":
            assert angle.max() < 1e-6  # arccos near 1: ~sqrt(machine eps)
        else:
            assert angle[~first].max() < 1e-6 and angle[first].min() > 1e-3


def test_planar_goals_follow_the_rule_and_stay_in_the_limits() -> None:
    sampler = GoalSampler(GoalSamplerConfig(wrist_coupling_rule="planar"), seed=5)
    kinematics = sampler.kinematics
    goals = [sampler.sample() for _ in range(300)]
    q = np.array([g.joint_positions for g in goals])
    np.testing.assert_allclose(q[:, 1] + q[:, 2] + q[:, 3], 0.0, atol=1e-12)
    assert np.all(q >= POSITION_LIMITS[:, 0]) and np.all(q <= POSITION_LIMITS[:, 1])
    assert on_first_branch(q).any()  # the region is sampled, only its wrist differs
    for goal in goals[:20]:
        pose = kinematics.fk(goal.joint_positions)
        np.testing.assert_allclose(pose.position, goal.position, atol=1e-12)


def test_the_paper_rule_stays_the_default() -> None:
    assert TaskConfig().wrist_coupling_rule == "paper"
    assert GoalSamplerConfig().wrist_coupling_rule == "paper"
    paper = GoalSampler(GoalSamplerConfig(), seed=1).sample().joint_positions
    assert paper[3] == pytest.approx(paper_wrist_1(paper[1], paper[2]), abs=1e-12)


def test_planar_increment_brings_wrist_1_onto_the_rule() -> None:
    task = ReachTask(TaskConfig(wrist_coupling_rule="planar"))
    q = np.array([0.3, -PI + 0.1, 2.0, 0.0, 0.1, 0.2])  # on the paper's first branch
    assert on_first_branch(q)
    q[3] = planar_wrist_1(q[1], q[2])
    action = np.array([0.1, 0.4, 0.5, -1.0, 0.0, 0.0])  # the 4th value is ignored
    target = q + task.action_to_increment(action, q)
    assert on_first_branch(target)
    assert target[1] + target[2] + target[3] == pytest.approx(0.0, abs=1e-12)
    # The paper's rule, from its own wrist_1 there, keeps wrist_1 = -pi - shoulder_lift:
    # 0.88 rad off the planar angle at the target.
    paper = ReachTask(TaskConfig())
    q_paper = q.copy()
    q_paper[3] = paper_wrist_1(q[1], q[2])
    paper_target = q_paper + paper.action_to_increment(action, q_paper)
    assert paper_target[3] == pytest.approx(-PI - paper_target[1], abs=1e-12)
    assert abs(paper_target[3] - target[3]) > 0.5


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6),
       st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=6, max_size=6))
def test_planar_increments_never_exceed_one_step(action, joints) -> None:
    task = ReachTask(TaskConfig(wrist_coupling_rule="planar"))
    increment = task.action_to_increment(np.array(action), np.array(joints))
    assert np.all(np.abs(increment) <= MAX_STEP_RAD + 1e-12)


def test_mismatched_rules_are_refused_and_a_free_wrist_takes_either() -> None:
    cfg = ExperimentConfig()
    cfg.task.wrist_coupling_rule = "planar"
    with pytest.raises(ConfigError, match=r"wrist_coupling_rule 'planar'.*'paper' differ"):
        cfg.validate()
    cfg.goals.wrist_coupling_rule = "planar"
    cfg.validate()
    free = ExperimentConfig()
    free.task.wrist_coupling = False
    free.goals.wrist_coupling_rule = "planar"
    free.validate()  # a free wrist_1 reaches goals of either rule


@pytest.mark.parametrize("section", ["task", "goals"])
def test_an_unknown_rule_is_refused(section: str) -> None:
    cfg = ExperimentConfig()
    getattr(cfg, section).wrist_coupling_rule = "curvy"
    with pytest.raises(ConfigError, match=f"{section}: wrist_coupling_rule must be one of"):
        cfg.validate()


def test_the_gym_env_carries_the_rule() -> None:
    cfg = ExperimentConfig()
    cfg.task.wrist_coupling_rule = cfg.goals.wrist_coupling_rule = "planar"
    env = PcclReachEnv.from_config(cfg.validate())
    assert env.task.config.wrist_coupling_rule == "planar"
    assert env.goal_sampler.config.wrist_coupling_rule == "planar"
    with pytest.raises(ValueError, match="wrist_coupling_rule must agree"):
        PcclReachEnv(wrist_coupling_rule="planar", goal_config=GoalSamplerConfig())


# -- serve: goals a planar-coupled arm cannot reach are refused before the arm moves -------
def test_the_planar_arm_keeps_the_tool_axis_horizontal() -> None:
    """What the validator's tool-axis rule rests on, over goals from the planar sampler."""
    from pccl_agent.task.validation import tool_axis_tilt

    sampler = GoalSampler(GoalSamplerConfig(wrist_coupling_rule="planar"), seed=7)
    tilts = [tool_axis_tilt(sampler.sample().quat_xyzw) for _ in range(200)]
    assert max(tilts) < 1e-9
    paper = GoalSampler(GoalSamplerConfig(), seed=7)
    goals = [paper.sample() for _ in range(400)]
    first = [tool_axis_tilt(g.quat_xyzw) for g in goals if on_first_branch(g.joint_positions)]
    assert first and max(first) > 0.1  # the paper's first branch tilts it: no such rule there


def test_a_tilted_goal_is_refused_with_the_reason_and_a_level_one_accepted() -> None:
    import pinocchio as pin

    from pccl_agent.task.validation import GoalValidator, WorkspaceConfig, tool_axis_tilt

    goal = GoalSampler(GoalSamplerConfig(wrist_coupling_rule="planar"), seed=3).sample()
    validator = GoalValidator(WorkspaceConfig(max_tool_axis_tilt=0.02))
    assert validator.check("base_link", goal.position, goal.quat_xyzw).ok
    rotation = pin.Quaternion(goal.quat_xyzw[3], *goal.quat_xyzw[:3]).toRotationMatrix()
    tool_z = rotation[:, 2]
    axis = np.cross(tool_z, [0.0, 0.0, 1.0])  # horizontal, perpendicular to the tool axis
    axis /= np.linalg.norm(axis)
    for angle, accepted in ((0.01, True), (0.1, False)):
        tilted = pin.AngleAxis(angle, axis).toRotationMatrix() @ rotation
        quat = pin.Quaternion(tilted).coeffs()  # x, y, z, w
        assert tool_axis_tilt(quat) == pytest.approx(angle, abs=1e-9)
        verdict = validator.check("base_link", goal.position, quat)
        assert verdict.ok == accepted
        if not accepted:
            assert "tilts 0.100 rad out of the horizontal plane" in verdict.reason
    # Without the rule (the default) the tilted goal passes the workspace checks.
    assert GoalValidator(WorkspaceConfig(), envelope=validator.envelope).check(
        "base_link", goal.position, quat).ok


@pytest.mark.parametrize("bad", [-0.1, float("nan")])
def test_an_invalid_tilt_bound_is_refused(bad: float) -> None:
    from pccl_agent.task.validation import WorkspaceConfig

    with pytest.raises(ValueError, match="max_tool_axis_tilt"):
        WorkspaceConfig(max_tool_axis_tilt=bad).validate()


def test_serve_bounds_the_tilt_by_epsilon_only_for_a_planar_policy() -> None:
    from pccl_agent.apps import serve

    args = serve.build_parser().parse_args(["--checkpoint", "x", "--epsilon", "0.03"])
    planar = ExperimentConfig()
    planar.task.wrist_coupling_rule = planar.goals.wrist_coupling_rule = "planar"
    assert serve.resolve_workspace(args, planar.validate()).max_tool_axis_tilt == 0.03
    assert serve.resolve_workspace(args, ExperimentConfig()).max_tool_axis_tilt == math.inf
    free = ExperimentConfig()
    free.task.wrist_coupling = False
    free.goals.wrist_coupling_rule = "planar"
    assert serve.resolve_workspace(args, free.validate()).max_tool_axis_tilt == math.inf
