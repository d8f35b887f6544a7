"""The viewer's page state (``pccl_sim_bridge.viewer.display``) on a real viser server, no
browser: the arm stays hidden until a joint state, links sit where the FK puts them, the goal
and tool frames, epsilon and the results list show what they were given."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import viser

from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.viewer.display import RESULTS_SHOWN, ArmDisplay, format_result
from pccl_sim_bridge.viewer.scene import ArmScene


@pytest.fixture(scope="module")
def display() -> Iterator[ArmDisplay]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield ArmDisplay(server, ArmScene(), "test")
    finally:
        server.stop()


def test_the_arm_appears_with_its_first_joint_state_where_the_fk_puts_it(
        display: ArmDisplay) -> None:
    frames = display._link_frames
    assert not any(f.visible for f in frames.values())  # nothing drawn before a state
    assert display._status.content == "waiting for `joint_states`"
    q = np.asarray(PAPER_INITIAL_POSE)
    display.show_joints(q)
    expected = display.scene.link_poses(q)
    for link, frame in frames.items():
        assert frame.visible
        np.testing.assert_allclose(frame.position, expected[link][0], atol=1e-9)
        np.testing.assert_allclose(frame.wxyz, expected[link][1], atol=1e-9)
    np.testing.assert_allclose(display._tool.position, display.scene.tool_pose(q)[0])
    assert display._status.content == "joints (deg): -90.0, -90.0, 0.0, 90.0, 90.0, -90.0"


def test_the_tool_frame_follows_the_arms_own_pose_message(display: ArmDisplay) -> None:
    display.show_joints(np.zeros(6), ([0.1, 0.2, 0.3], [0.0, 0.0, 1.0, 0.0]), stamp_s=1.5)
    np.testing.assert_allclose(display._tool.position, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(display._tool.wxyz, [0.0, 0.0, 0.0, 1.0])  # w first for viser
    assert display._status.content.startswith("joints (deg) at t = 1.50 s: ")


def test_goal_epsilon_and_results(display: ArmDisplay) -> None:
    display.show_joints(np.zeros(6), ([0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]))
    display.show_goal([0.1, 0.2, 0.35], [0.0, 1.0, 0.0, 0.0])
    assert display._goal.visible
    np.testing.assert_allclose(display._goal.wxyz, [0.0, 0.0, 1.0, 0.0])
    assert display._errors.content == "tool to goal: 5.0 cm"
    display.hide_goal()
    assert not display._goal.visible and display._errors.content == ""
    display.show_epsilon(0.02)
    assert display._epsilon.content == "epsilon: **0.02**"
    display.show_epsilon(None)
    assert display._epsilon.content == "epsilon: -"
    for k in range(RESULTS_SHOWN + 2):
        display.show_result(0, "", {"outcome": "reached", "steps": str(k)})
    lines = display._result_list.content.splitlines()
    assert lines[0] == "reach results (newest first):"
    items = [line for line in lines if line.startswith("- ")]
    assert len(items) == RESULTS_SHOWN
    assert items[0] == f"- **OK** reached, {RESULTS_SHOWN + 1} steps"


def test_a_result_line_says_what_a_person_needs() -> None:
    values = {"outcome": "budget_exhausted", "steps": "100", "position_error_m": "0.0312",
              "orientation_error_rad": "0.25", "epsilon": "0.02"}
    assert format_result(1, "not within 0.02 after 100 steps", values) == (
        "**WARN** budget_exhausted, 100 steps, 3.1 cm / 0.250 rad, eps 0.02 "
        "(not within 0.02 after 100 steps)")
    assert format_result(2, "goal rejected: outside the reach", {
        "outcome": "rejected", "steps": "0", "position_error_m": "nan"}) == (
        "**ERROR** rejected, 0 steps (goal rejected: outside the reach)")
