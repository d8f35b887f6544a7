"""Untrusted commands thrown at the real sim_node handler: refused cleanly, never moving.

The handler is the node's own subscription callback, called in process with messages that
hypothesis builds (NaN, inf, huge values, wrong lengths, unknown or duplicate names, old
stamps). A refused command must leave the arm where it was and the node able to serve the
next good command; an accepted one moves the arm by at most one clamped step.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import rclpy
from conftest import next_domain_id
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from pccl_msgs_py.contract import JOINT_NAMES, MAX_STEP_RAD, POSITION_LIMITS
from pccl_msgs_py.conversions import ns_to_stamp
from pccl_sim_bridge.sim_node import SimArmNode

CASES = {"tried": 0, "refused": 0}

names_strategy = st.one_of(
    st.permutations(list(JOINT_NAMES)),
    st.lists(st.sampled_from([*JOINT_NAMES, "elbow", "", "wrist_4_joint"]), max_size=8),
)
values_strategy = st.one_of(
    st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1.0, 1.0),
                       st.sampled_from([1e300, -1e300, 0.0])), max_size=8))


@pytest.fixture(scope="module")
def node():
    saved = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(next_domain_id())  # nobody else hears this node
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["test", "--ros-args", "-p", "mode:=kinematic",
                                  "-p", "idle_publish_hz:=0.0", "--log-level", "fatal"])
    node = SimArmNode(context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = saved
        print(f"\nbad-input cases tried: {CASES['tried']}, refused: {CASES['refused']}")


def command(names, values, stamp_ns: int) -> bytes:
    """The command as sim_node's raw subscription hands it over: serialized by rclpy."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return serialize_message(msg)


def is_valid(names, values) -> bool:
    return (len(names) == 6 and sorted(names) == sorted(JOINT_NAMES) and len(values) == 6
            and all(math.isfinite(v) for v in values))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(names=names_strategy, values=values_strategy, stamp_back=st.integers(-5, 5))
def test_any_command_is_applied_or_refused_without_moving(node, names, values,
                                                          stamp_back: int) -> None:
    CASES["tried"] += 1
    before = node.sim.setpoint.copy()
    last = node._last_stamp_ns
    stamp = max(0, last + 1 - stamp_back) if stamp_back > 0 else last + 1 + abs(stamp_back)
    node._on_increment(command(names, values, stamp))
    after = node.sim.setpoint
    accepted = is_valid(names, values) and stamp > last
    if not accepted:
        CASES["refused"] += 1
        np.testing.assert_array_equal(after, before)  # no motion at all
        assert node._last_stamp_ns == last
    else:
        assert node._last_stamp_ns == stamp
        assert np.all(np.abs(after - before) <= MAX_STEP_RAD + 1e-12)
        assert np.all(after >= POSITION_LIMITS[:, 0]) and np.all(after <= POSITION_LIMITS[:, 1])
    # ... and the node still serves the next good command.
    good = node._last_stamp_ns + 1
    node._on_increment(command(JOINT_NAMES, [0.01] * 6, good))
    assert node._last_stamp_ns == good
