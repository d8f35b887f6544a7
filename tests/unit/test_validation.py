"""Goal validation (ROS-free): the reach shell against FK, the table, the optional box,
untrusted values (NaN, inf, bad quaternions, frames), and the example client's poses."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_agent.task.goals import GoalSampler, GoalSamplerConfig
from pccl_agent.task.validation import (
    QUAT_NORM_TOLERANCE,
    GoalValidator,
    WorkspaceConfig,
    reach_envelope,
)
from pccl_agent.task.wrist import couple_wrist
from pccl_sim_bridge.kinematics import UR5eKinematics

KIN = UR5eKinematics()
ENVELOPE = reach_envelope(KIN)
EXAMPLE = Path(__file__).parents[2] / "examples" / "push_and_grasp_client.py"
DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # tool z pointing down (Rx(pi))
UP = np.array([0.0, 0.0, 0.0, 1.0])  # identity: tool z pointing up


def validator(**overrides) -> GoalValidator:
    return GoalValidator(WorkspaceConfig(**overrides), envelope=ENVELOPE)


def test_the_envelope_comes_from_the_kinematics() -> None:
    np.testing.assert_allclose(ENVELOPE.shoulder, [0.0, 0.0, 0.1625], atol=1e-12)
    np.testing.assert_allclose(ENVELOPE.wrist_offset, [0.0, 0.0, -0.0996], atol=1e-12)
    # Every FK position lies in the shell, and the shell is tight (within 1 mm).
    rng = np.random.default_rng(0)
    limits = KIN.position_limits
    positions, _ = KIN.fk_batch(rng.uniform(limits[:, 0], limits[:, 1], size=(3000, 6)))
    r = np.linalg.norm(positions - ENVELOPE.shoulder, axis=1)
    assert ENVELOPE.min_reach - 1e-9 <= r.min() and r.max() <= ENVELOPE.max_reach + 1e-9
    stretched = np.linalg.norm(KIN.fk(np.array([0, 0, 0, -2.356, -1.309, 0])).position
                               - ENVELOPE.shoulder)
    assert ENVELOPE.max_reach - 1e-3 <= stretched <= ENVELOPE.max_reach + 1e-9
    assert 0.96 < ENVELOPE.max_reach < 0.98 and 0.0 < ENVELOPE.min_reach < 0.1


def test_the_wrist_offset_does_not_depend_on_wrist_3() -> None:
    import pinocchio as pin

    model, data = KIN.model, KIN.model.createData()
    tool = model.getFrameId("tool0")
    for q6 in (-2.0, 0.0, 1.3):
        pin.framesForwardKinematics(model, data, np.array([0.3, -1.0, 0.7, 0.2, -0.5, q6]))
        offset = (data.oMf[tool].inverse() * data.oMi[5]).translation
        np.testing.assert_allclose(offset, ENVELOPE.wrist_offset, atol=1e-12)


def test_every_training_goal_is_accepted() -> None:
    """The sampler's goals (reachable, above the table) must never be refused."""
    check = validator().check
    for seed, cfg in ((0, GoalSamplerConfig()), (1, GoalSamplerConfig(wrist_coupling=False))):
        sampler = GoalSampler(cfg, KIN, seed=seed)
        for _ in range(300):
            goal = sampler.sample()
            verdict = check("base_link", goal.position, goal.quat_xyzw)
            assert verdict.ok, verdict.reason
            np.testing.assert_array_equal(verdict.position, goal.position)
            np.testing.assert_array_equal(verdict.quat_xyzw, goal.quat_xyzw)  # untouched


@pytest.mark.parametrize(("frame", "position", "quat", "words"), [
    ("map", (0.4, -0.3, 0.3), DOWN, "frame_id 'map' is not 'base_link'"),
    ("", (0.4, -0.3, 0.3), DOWN, "frame_id empty"),
    ("base", (0.4, -0.3, 0.3), DOWN, "no TF lookups"),
    ("base_link", (math.nan, -0.3, 0.3), DOWN, "non-finite"),
    ("base_link", (0.4, math.inf, 0.3), DOWN, "non-finite"),
    ("base_link", (0.4, -0.3, 0.3), (math.nan, 0, 0, 1), "non-finite"),
    ("base_link", (0.4, -0.3, 0.3), (0, 0, 0, -math.inf), "non-finite"),
    ("base_link", (0.4, -0.3, 0.3), (0, 0, 0, 2.0), "norm 2.000000"),
    ("base_link", (0.4, -0.3, 0.3), (0, 0, 0, 0), "norm 0.000000"),
    ("base_link", (0.4, -0.3, 0.3), (0.5, 0.5, 0.5, 0.51), "not 1"),
    ("base_link", (3.0, 0.0, 0.3), DOWN, "beyond the arm's reach of 0.969 m"),
    ("base_link", (0.0, 0.0, 1.2), DOWN, "beyond the arm's reach"),
    ("base_link", (0.01, 0.01, 0.17), DOWN, "inside the arm's inner reach"),
    ("base_link", (0.4, -0.3, -0.1), DOWN, "below the table"),
    ("base_link", (0.4, -0.3, 0.03), DOWN, "below the table"),
    ("base_link", (0.4, -0.3, 0.1), UP, "wrist centre would be at z = 0.000 m"),
    ("base_link", (0.4, -0.3, (0.3, 0.1)), DOWN, "needs a position"),
    ("base_link", (0.4, -0.3), DOWN, "needs a position"),
])
def test_bad_goals_are_refused_with_a_reason(frame, position, quat, words) -> None:
    verdict = validator().check(frame, position, quat)
    assert not verdict.ok and verdict.position is None
    assert words in verdict.reason, verdict.reason
    with pytest.raises(ValueError, match="refused"):
        _ = verdict.pose7


def test_every_workspace_violation_is_listed() -> None:
    verdict = validator(box_lower=(-0.5, -0.5, 0.1), box_upper=(0.5, 0.5, 0.8)).check(
        "base_link", (2.0, 0.0, -0.5), DOWN)
    assert not verdict.ok
    for words in ("beyond the arm's reach", "below the table", "outside the configured box"):
        assert words in verdict.reason


def test_a_nearly_unit_quaternion_is_renormalised() -> None:
    quat = DOWN * (1 + 0.5 * QUAT_NORM_TOLERANCE)
    verdict = validator().check("base_link", (0.4, -0.3, 0.3), quat)
    assert verdict.ok
    assert np.linalg.norm(verdict.quat_xyzw) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(verdict.pose7, [0.4, -0.3, 0.3, 1, 0, 0, 0], atol=1e-15)
    assert QUAT_NORM_TOLERANCE == 1e-3  # the contract's tolerance (conversions.py)


def test_table_margin_and_box_come_from_the_config() -> None:
    at = (0.4, -0.3, 0.12)
    assert validator().check("base_link", at, DOWN).ok
    assert not validator(table_height=0.08).check("base_link", at, DOWN).ok
    assert not validator(min_clearance=0.2).check("base_link", at, DOWN).ok
    far = ENVELOPE.shoulder + np.array([0.0, -(ENVELOPE.max_reach - 0.02), 0.0])
    assert validator().check("base_link", far, DOWN).ok
    verdict = validator(reach_margin=0.05).check("base_link", far, DOWN)
    assert not verdict.ok and "reach of 0.919 m" in verdict.reason
    box = {"box_lower": (0.3, -0.4, 0.1), "box_upper": (0.5, -0.2, 0.4)}
    assert validator(**box).check("base_link", at, DOWN).ok
    verdict = validator(**box).check("base_link", (0.2, -0.3, 0.3), DOWN)
    assert not verdict.ok and "outside the configured box" in verdict.reason


@pytest.mark.parametrize(("overrides", "words"), [
    ({"table_height": math.nan}, "table_height"),
    ({"reach_margin": -0.1}, "reach_margin"),
    ({"quat_norm_tolerance": 0.0}, "quat_norm_tolerance"),
    ({"box_lower": (0, 0, 0)}, "together"),
    ({"box_lower": (0, 0), "box_upper": (1, 1)}, "3 values"),
    ({"box_lower": (0, 0, 1), "box_upper": (1, 1, 0)}, "<= box_upper"),
    ({"box_lower": (0, 0, math.nan), "box_upper": (1, 1, 1)}, "finite"),
    ({"frame_id": ""}, "frame_id"),
])
def test_bad_workspace_configs_are_refused(overrides, words) -> None:
    with pytest.raises(ValueError, match=words):
        WorkspaceConfig(**overrides).validate()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=7,
                max_size=7),
       st.sampled_from(["base_link", "map", "", "base_link "]))
def test_any_input_gets_a_verdict_never_an_exception(values, frame) -> None:
    verdict = validator().check(frame, values[:3], values[3:])
    if verdict.ok:
        assert frame == "base_link" and np.all(np.isfinite(verdict.pose7))
        assert abs(np.linalg.norm(verdict.quat_xyzw) - 1.0) < 1e-12
        assert verdict.position[2] >= 0.05
    else:
        assert verdict.reason


def _example_module():
    spec = importlib.util.spec_from_file_location("push_and_grasp_client", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return module


def test_the_example_clients_poses_are_reachable_and_valid() -> None:
    """Each waypoint is the FK of its joints (rounded to 1e-6), coupled, in the sampling
    box, ~0.15 m or more above the table, and accepted by the validator."""
    example = _example_module()
    assert [w.scenario for w in example.WAYPOINTS] == ["push", "push", "grasp", "grasp"]
    sampler_cfg = GoalSamplerConfig()
    sampler = GoalSampler(sampler_cfg, KIN)
    check = validator().check
    for w in example.WAYPOINTS:
        q = np.array(w.joints)
        np.testing.assert_allclose(couple_wrist(q), q, atol=1e-12, err_msg=w.name)
        lower, upper = np.array(sampler_cfg.sampling_lower), np.array(sampler_cfg.sampling_upper)
        assert np.all(q[[0, 1, 2, 4, 5]] >= lower[[0, 1, 2, 4, 5]]), w.name
        assert np.all(q[[0, 1, 2, 4, 5]] <= upper[[0, 1, 2, 4, 5]]), w.name
        assert sampler.is_valid(q) and np.all(KIN.frame_heights(q) >= 0.145), w.name
        pose = KIN.fk(q)
        np.testing.assert_allclose(w.position, pose.position, atol=1e-6, err_msg=w.name)
        np.testing.assert_allclose(w.quat_xyzw, pose.quat_xyzw, atol=1e-6, err_msg=w.name)
        assert check("base_link", w.position, w.quat_xyzw).ok, w.name
    push_a, push_b = example.WAYPOINTS[:2]
    assert np.linalg.norm(np.subtract(push_b.position, push_a.position)) == pytest.approx(
        0.17, abs=0.005)
