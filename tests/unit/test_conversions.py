"""Message <-> numpy conversions: JointState and PoseStamped both ways, stamps, and the
checks that refuse what an arm or an agent must never act on."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from pccl_msgs_py.contract import BASE_FRAME, JOINT_NAMES, NUM_JOINTS, ContractError
from pccl_msgs_py.conversions import (
    QUAT_NORM_TOLERANCE,
    command_increment,
    command_increment_from_fields,
    increment_from_fields,
    increment_from_msg,
    increment_msg,
    joint_positions_from_msg,
    joint_state_msg,
    ns_to_stamp,
    pose_from_msg,
    pose_from_values,
    pose_msg,
    stamp_to_ns,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
six_values = st.lists(finite, min_size=NUM_JOINTS, max_size=NUM_JOINTS)
MAX_STAMP_NS = (2**31 - 1) * 1_000_000_000 + 999_999_999
"""builtin_interfaces/Time has an int32 ``sec``."""


# -- JointState conversions ----------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(values=six_values, ns=st.integers(0, MAX_STAMP_NS))
def test_joint_state_round_trip(values: list[float], ns: int) -> None:
    arr = np.array(values)
    msg = joint_state_msg(arr, ns_to_stamp(ns), velocities=arr * 0.5, efforts=-arr)
    assert list(msg.name) == list(JOINT_NAMES)
    assert stamp_to_ns(msg.header.stamp) == ns
    np.testing.assert_array_equal(joint_positions_from_msg(msg), arr)
    np.testing.assert_array_equal(np.array(msg.velocity), arr * 0.5)
    np.testing.assert_array_equal(np.array(msg.effort), -arr)
    cmd = increment_msg(arr, ns_to_stamp(ns))
    np.testing.assert_array_equal(increment_from_msg(cmd), arr)
    assert len(cmd.velocity) == 0 and len(cmd.effort) == 0


@settings(max_examples=100, deadline=None)
@given(names=st.permutations(JOINT_NAMES), values=six_values)
def test_increment_from_msg_maps_by_name(names: list[str], values: list[float]) -> None:
    msg = JointState(name=list(names), position=values)
    ordered = increment_from_msg(msg)
    for name, value in zip(names, values, strict=True):
        assert ordered[JOINT_NAMES.index(name)] == value


def test_increment_from_msg_refuses_bad_commands() -> None:
    with pytest.raises(ContractError, match="'position' is empty"):
        increment_from_msg(JointState(name=list(JOINT_NAMES), velocity=[0.1] * 6))
    with pytest.raises(ContractError, match="non-finite"):
        increment_from_msg(JointState(name=list(JOINT_NAMES), position=[0, 0, math.nan, 0, 0, 0]))
    with pytest.raises(ContractError, match="duplicate"):
        increment_from_msg(JointState(name=[*JOINT_NAMES[:5], JOINT_NAMES[0]], position=[0.0] * 6))
    with pytest.raises(ContractError, match="pccl/joint_increment"):
        increment_from_msg(JointState(name=list(JOINT_NAMES[:5]), position=[0.0] * 5))


# -- PoseStamped conversions ---------------------------------------------------------------
unit_quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(lambda q: q / np.linalg.norm(q))


@settings(max_examples=200, deadline=None)
@given(position=st.lists(st.floats(-10, 10), min_size=3, max_size=3), quat=unit_quats,
       ns=st.integers(0, MAX_STAMP_NS))
def test_pose_round_trip(position: list[float], quat: np.ndarray, ns: int) -> None:
    msg = pose_msg(np.array(position), quat, ns_to_stamp(ns))
    assert msg.header.frame_id == BASE_FRAME
    assert stamp_to_ns(msg.header.stamp) == ns
    p, q = pose_from_msg(msg)
    np.testing.assert_array_equal(p, position)
    np.testing.assert_allclose(q, quat, rtol=0, atol=1e-15)


def _pose(quat=(0.0, 0.0, 0.0, 1.0), position=(0.1, 0.2, 0.3), frame=BASE_FRAME) -> PoseStamped:
    return pose_msg(np.array(position), np.array(quat), Time(sec=1), frame_id=frame)


@pytest.mark.parametrize("frame", ["base", "world", "", "/base_link", "tool0"])
def test_pose_from_msg_refuses_other_frames(frame: str) -> None:
    with pytest.raises(ContractError, match="frame_id"):
        pose_from_msg(_pose(frame=frame))
    p, _ = pose_from_msg(_pose(frame=frame), expected_frame=frame)
    np.testing.assert_array_equal(p, [0.1, 0.2, 0.3])


@pytest.mark.parametrize(("position", "quat"), [
    ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, math.inf, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, math.nan, 1.0)),
    ((0.0, 0.0, 0.0), (0.0, -math.inf, 0.0, 1.0)),
])
def test_pose_from_msg_refuses_non_finite(position: tuple, quat: tuple) -> None:
    with pytest.raises(ContractError, match="non-finite"):
        pose_from_msg(_pose(quat=quat, position=position))


@pytest.mark.parametrize("quat", [
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 1.01),
    (0.0, 0.0, 0.0, 0.99),
    (1.0, 1.0, 1.0, 1.0),
])
def test_pose_from_msg_refuses_non_unit_quaternion(quat: tuple) -> None:
    with pytest.raises(ContractError, match="norm"):
        pose_from_msg(_pose(quat=quat))


def test_pose_from_msg_renormalises_nearly_unit_quaternion() -> None:
    near = np.array([0.0, 0.0, 0.0, 1.0 + 0.5 * QUAT_NORM_TOLERANCE])
    _, q = pose_from_msg(_pose(quat=near))
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(q, [0.0, 0.0, 0.0, 1.0], atol=1e-15)


# -- stamps ----------------------------------------------------------------------------------
@settings(max_examples=500, deadline=None)
@given(ns=st.integers(0, MAX_STAMP_NS))
def test_stamp_ns_round_trip(ns: int) -> None:
    stamp = ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_to_ns(stamp) == ns


@settings(max_examples=200, deadline=None)
@given(a=st.integers(0, MAX_STAMP_NS), b=st.integers(0, MAX_STAMP_NS))
def test_stamp_ns_preserves_order(a: int, b: int) -> None:
    sa, sb = ns_to_stamp(a), ns_to_stamp(b)
    assert (stamp_to_ns(sa) < stamp_to_ns(sb)) == (a < b)
    assert ((sa.sec, sa.nanosec) < (sb.sec, sb.nanosec)) == (a < b)


def test_stamp_examples_and_negative() -> None:
    assert stamp_to_ns(Time(sec=3, nanosec=7)) == 3_000_000_007
    stamp = ns_to_stamp(1_500_000_000)
    assert (stamp.sec, stamp.nanosec) == (1, 500_000_000)
    with pytest.raises(ContractError, match="negative"):
        ns_to_stamp(-1)


def test_stamp_zero_and_the_largest_time() -> None:
    assert (ns_to_stamp(0).sec, ns_to_stamp(0).nanosec) == (0, 0)
    top = ns_to_stamp(MAX_STAMP_NS)
    assert (top.sec, top.nanosec) == (2**31 - 1, 999_999_999)
    assert stamp_to_ns(ns_to_stamp(999_999_999)) == 999_999_999  # no carry into sec


# -- what a message without the optional fields carries -------------------------------------
def test_joint_state_without_velocity_or_effort_leaves_them_empty() -> None:
    msg = joint_state_msg(np.arange(6.0), ns_to_stamp(9))
    assert list(msg.velocity) == [] and list(msg.effort) == []
    assert msg.header.frame_id == ""
    assert all(type(v) is float for v in msg.position)


def test_joint_positions_from_msg_names_the_topic_it_refuses() -> None:
    msg = JointState(name=list(JOINT_NAMES[:5]), position=[0.0] * 5)
    with pytest.raises(ContractError, match="my_topic"):
        joint_positions_from_msg(msg, what="my_topic")


def test_increment_from_fields_takes_a_numpy_array_and_maps_by_name() -> None:
    got = increment_from_fields(tuple(reversed(JOINT_NAMES)), np.arange(6.0))
    np.testing.assert_array_equal(got, np.arange(6.0)[::-1])
    with pytest.raises(ContractError, match="'position' is empty"):
        increment_from_fields(JOINT_NAMES, np.zeros(0))


# -- lockstep: every command needs a newer stamp --------------------------------------------
@pytest.mark.parametrize(("stamp_ns", "last_ns"), [(5, 5), (4, 5), (0, 0), (0, 1)])
def test_a_command_stamped_at_or_before_the_last_is_refused(stamp_ns: int, last_ns: int
                                                            ) -> None:
    with pytest.raises(ContractError, match=rf"stale or repeated stamp {stamp_ns} ns .*"
                                            rf"last accepted {last_ns} ns"):
        command_increment_from_fields(JOINT_NAMES, [0.1] * 6, stamp_ns, last_ns)


def test_a_newer_command_is_accepted_from_the_first_one_on() -> None:
    np.testing.assert_array_equal(
        command_increment_from_fields(JOINT_NAMES, [0.1] * 6, 0, -1), [0.1] * 6)  # before any
    msg = increment_msg(np.full(6, -0.2), ns_to_stamp(1_000_000_001))
    np.testing.assert_array_equal(command_increment(msg, 1_000_000_000), np.full(6, -0.2))
    with pytest.raises(ContractError, match="stale"):
        command_increment(msg, 1_000_000_001)


def test_a_bad_command_is_refused_for_its_content_before_its_stamp() -> None:
    """An empty command says what is wrong with it, even when its stamp is also stale."""
    with pytest.raises(ContractError, match="'position' is empty"):
        command_increment_from_fields(JOINT_NAMES, [], 1, 5)


# -- the quaternion norm: the tolerance's edges and bit-identity ----------------------------
def test_the_norm_tolerance_is_inclusive_within_and_refuses_just_past_it() -> None:
    inside = (0.0, 0.0, 0.0, 1.0 + 0.99 * QUAT_NORM_TOLERANCE)
    outside = (0.0, 0.0, 0.0, 1.0 + 1.01 * QUAT_NORM_TOLERANCE)
    _, q = pose_from_values(BASE_FRAME, (0.0, 0.0, 0.0, *inside))
    assert q[3] == pytest.approx(1.0, abs=1e-15)
    with pytest.raises(ContractError, match=r"norm 1\.001010"):
        pose_from_values(BASE_FRAME, (0.0, 0.0, 0.0, *outside))
    low = (0.0, 0.0, 0.0, 1.0 - 1.01 * QUAT_NORM_TOLERANCE)
    with pytest.raises(ContractError, match="norm"):
        pose_from_values(BASE_FRAME, (0.0, 0.0, 0.0, *low))


def test_a_quaternion_within_1e_12_of_unit_crosses_bit_identically() -> None:
    q = np.array([0.5, -0.5, 0.5, 0.5]) * (1.0 + 5e-13)
    _, got = pose_from_values(BASE_FRAME, (1.0, 2.0, 3.0, *q))
    assert got.tobytes() == q.tobytes()  # not divided by its norm
    q2 = np.array([0.5, -0.5, 0.5, 0.5]) * (1.0 + 1e-9)
    _, got2 = pose_from_values(BASE_FRAME, (1.0, 2.0, 3.0, *q2))
    assert got2.tobytes() != q2.tobytes()
    assert math.sqrt(float(np.sum(got2 ** 2))) == pytest.approx(1.0, abs=1e-15)


def test_pose_errors_name_what_was_refused() -> None:
    with pytest.raises(ContractError, match=r"^pccl/goal: frame_id 'odom' is not 'base_link'"):
        pose_from_values("odom", (0, 0, 0, 0, 0, 0, 1), what="pccl/goal")
    with pytest.raises(ContractError, match=r"^pccl/goal: non-finite"):
        pose_from_values(BASE_FRAME, (0, 0, math.nan, 0, 0, 0, 1), what="pccl/goal")
