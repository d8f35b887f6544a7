"""The contract: joint order by name, message conversions, stamps, constants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from pccl_msgs_py import contract
from pccl_msgs_py.contract import (
    BASE_FRAME,
    JOINT_NAMES,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    ContractError,
    order_by_name,
    validate_joint_vector,
    within_limits,
)
from pccl_msgs_py.conversions import (
    QUAT_NORM_TOLERANCE,
    increment_from_msg,
    increment_msg,
    joint_positions_from_msg,
    joint_state_msg,
    ns_to_stamp,
    pose_from_msg,
    pose_msg,
    stamp_to_ns,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
six_values = st.lists(finite, min_size=NUM_JOINTS, max_size=NUM_JOINTS)
MAX_STAMP_NS = (2**31 - 1) * 1_000_000_000 + 999_999_999
"""builtin_interfaces/Time has an int32 ``sec``."""


# -- order_by_name -------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(names=st.permutations(JOINT_NAMES), values=six_values)
def test_order_by_name_maps_any_permutation(names: list[str], values: list[float]) -> None:
    ordered = order_by_name(names, values)
    assert ordered.shape == (NUM_JOINTS,) and ordered.dtype == np.float64
    for name, value in zip(names, values, strict=True):
        assert ordered[JOINT_NAMES.index(name)] == value


def test_order_by_name_identity_and_reverse() -> None:
    values = np.arange(6.0)
    np.testing.assert_array_equal(order_by_name(JOINT_NAMES, values), values)
    np.testing.assert_array_equal(order_by_name(JOINT_NAMES[::-1], values), values[::-1])
    ordered = order_by_name(list(JOINT_NAMES), values)  # the answers' own order: a copy
    ordered[0] = 99.0
    assert values[0] == 0.0


@settings(max_examples=100, deadline=None)
@given(names=st.permutations(JOINT_NAMES), dupe_from=st.integers(0, 5), dupe_to=st.integers(0, 5))
def test_order_by_name_refuses_duplicates(names: list[str], dupe_from: int,
                                          dupe_to: int) -> None:
    if dupe_from == dupe_to:
        return
    names = list(names)
    names[dupe_to] = names[dupe_from]
    with pytest.raises(ContractError, match="duplicate"):
        order_by_name(names, np.zeros(6))


@pytest.mark.parametrize(("names", "n_values", "text"), [
    ([*JOINT_NAMES[:5], "gripper_joint"], 6, "unknown joint names"),
    ([*JOINT_NAMES[:5], "Wrist_3_joint"], 6, "unknown joint names"),  # case matters
    ([*JOINT_NAMES, "gripper_joint"], 7, "unknown joint names"),  # extra joints refused
    (list(JOINT_NAMES[:5]), 5, "missing joints"),
    ([], 0, "missing joints"),
    (list(JOINT_NAMES), 5, "6 names but 5 values"),
    (list(JOINT_NAMES), 7, "6 names but 7 values"),
    (list(JOINT_NAMES), 0, "6 names but 0 values"),
    (list(JOINT_NAMES[:5]), 6, "5 names but 6 values"),
])
def test_order_by_name_refuses_bad_names(names: list[str], n_values: int, text: str) -> None:
    with pytest.raises(ContractError, match=text):
        order_by_name(names, np.zeros(n_values), what="test")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_order_by_name_refuses_non_finite(bad: float) -> None:
    values = np.zeros(6)
    values[4] = bad
    with pytest.raises(ContractError, match="non-finite"):
        order_by_name(JOINT_NAMES, values)


def test_contract_error_is_a_value_error() -> None:
    assert issubclass(ContractError, ValueError)


def test_validate_joint_vector_and_within_limits() -> None:
    np.testing.assert_array_equal(validate_joint_vector([1, 2, 3, 4, 5, 6]), np.arange(1.0, 7))
    for bad in ([0.0] * 5, [[0.0] * 6], [0, 0, 0, 0, 0, math.nan]):
        with pytest.raises(ContractError):
            validate_joint_vector(bad)
    assert within_limits(np.array(PAPER_INITIAL_POSE))
    assert within_limits(POSITION_LIMITS[:, 0]) and within_limits(POSITION_LIMITS[:, 1])
    over = np.zeros(6)
    over[2] = math.pi + 1e-9
    assert not within_limits(over)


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


# -- constants -------------------------------------------------------------------------------
def test_contract_constants() -> None:
    assert JOINT_NAMES == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                           "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
    max_step = contract.MAX_STEP_RAD
    assert max_step == math.pi / 6
    assert POSITION_LIMITS.shape == (6, 2)
    np.testing.assert_array_equal(PAPER_INITIAL_POSE, [-math.pi / 2, -math.pi / 2, 0.0,
                                                       math.pi / 2, math.pi / 2, -math.pi / 2])
    for arr in (POSITION_LIMITS, PAPER_INITIAL_POSE, contract.MAX_JOINT_VELOCITY,
                contract.MAX_EFFORT):
        assert not arr.flags.writeable
    fixed = {"JOINT_STATES_TOPIC": "joint_states", "EE_POSE_TOPIC": "pccl/ee_pose",
             "JOINT_INCREMENT_TOPIC": "pccl/joint_increment", "RESET_SERVICE": "pccl/reset",
             "EPSILON_TOPIC": "pccl/epsilon"}
    for attr, name in fixed.items():
        assert getattr(contract, attr) == name
    for attr in dir(contract):
        if attr.endswith(("_TOPIC", "_SERVICE")):
            assert not getattr(contract, attr).startswith("/"), attr  # relative: namespaceable
