"""A recording as the viewer plays it (``pccl_sim_bridge.viewer.playback.Timeline``): the
state at any time is the last one recorded at or before it, and a bag with nothing to play
is refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_msgs_py.bags import BagError, BagWriter
from pccl_sim_bridge.viewer.playback import Timeline

S = 1_000_000_000


def test_the_timeline_answers_with_the_last_state_at_or_before_t(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "rec") as w:
        w.epsilon(5 * S, 0.05)
        w.goal(5 * S, [0.4, 0.0, 0.3], [0.0, 0.0, 0.0, 1.0])
        for k in range(4):
            w.joint_state(5 * S + k * S // 2, np.full(6, 0.1 * k))
            w.tool_pose(5 * S + k * S // 2, [0.1 * k, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0])
        w.reach_result(6 * S + S // 2, "WARN", "not within 0.05 after 3 steps",
                       {"outcome": "budget_exhausted", "steps": "3",
                        "position_error_m": "0.07", "orientation_error_rad": "0.1",
                        "epsilon": "0.05"})
    timeline = Timeline(tmp_path / "rec")
    assert timeline.duration_s == pytest.approx(1.5)
    np.testing.assert_allclose(timeline.at("joint_states", 0.0), np.zeros(6))
    np.testing.assert_allclose(timeline.at("joint_states", 0.99), np.full(6, 0.1))
    np.testing.assert_allclose(timeline.at("joint_states", 1.0), np.full(6, 0.2))
    position, _ = timeline.at("pccl/ee_pose", 1.6)
    np.testing.assert_allclose(position, [0.3, 0.0, 0.5])
    assert timeline.at("pccl/epsilon", 0.0) == 0.05
    assert timeline.results_upto(1.4) == []
    assert timeline.results_upto(1.5) == [
        "**WARN** budget_exhausted, 3 steps, 7.0 cm / 0.100 rad, eps 0.05 "
        "(not within 0.05 after 3 steps)"]
    assert timeline.count("joint_states") == 4 and timeline.count("pccl/goal") == 1


def test_a_recording_without_joint_states_is_refused(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "rec") as w:
        w.epsilon(0, 0.05)
    with pytest.raises(BagError, match="holds no joint_states: nothing to play"):
        Timeline(tmp_path / "rec")
