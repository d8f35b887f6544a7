"""``render --goal``: a pose a planner sent, parsed strictly (seven finite numbers, a unit
quaternion), as the goal the policy is rendered reaching."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.apps.render import parse_goal


def test_a_grasp_pose_becomes_a_goal() -> None:
    goal = parse_goal("0.400104,-0.399734,0.200035,0.270468,0.653335,-0.270601,0.65328")
    np.testing.assert_array_equal(goal.position, [0.400104, -0.399734, 0.200035])
    assert np.linalg.norm(goal.quat_xyzw) == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.isnan(goal.joint_positions))  # not known, and never used as known


@pytest.mark.parametrize("text, words", [
    ("1,2,3", "need seven finite numbers"),
    ("0,0,0.3,0,0,0,nan", "need seven finite numbers"),
    ("0,0,0.3,0,0,0,one", "is not seven comma-separated numbers"),
    ("0,0,0.3,0,0,0,2", "norm is 2.0000, not 1"),
])
def test_anything_else_is_refused_with_a_reason(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        parse_goal(text)
