"""The contract: joint order by name, joint vectors and limits, constants (the message
conversions are in test_conversions.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_msgs_py import contract
from pccl_msgs_py.contract import (
    JOINT_NAMES,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    ContractError,
    order_by_name,
    validate_joint_vector,
    within_limits,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
six_values = st.lists(finite, min_size=NUM_JOINTS, max_size=NUM_JOINTS)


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
