"""The lockstep messages as CDR bytes (pccl_msgs_py.wire) against rclpy's own serializer.

Both directions are checked on arbitrary messages: what we encode, rclpy decodes to the
same message; what rclpy encodes, we decode to the same fields. Frame ids of every length
matter most: they shift the alignment of everything after them.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from pccl_msgs_py.contract import BASE_FRAME, JOINT_NAMES, ContractError
from pccl_msgs_py.conversions import command_increment, pose_from_msg, pose_from_values
from pccl_msgs_py.wire import (
    decode_joint_state,
    decode_pose,
    encode_joint_state,
    encode_pose,
)

doubles = st.floats(allow_nan=False, width=64)
stamps = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)
frames = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=12)
names = st.lists(st.text(alphabet=st.characters(min_codepoint=33, max_codepoint=126),
                         min_size=1, max_size=20), max_size=8)


def typed_joint_state(stamp_ns: int, frame_id: str, joint_names: list[str],
                      position: list[float], velocity: list[float],
                      effort: list[float]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.name = joint_names
    msg.position, msg.velocity, msg.effort = position, velocity, effort
    return msg


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@settings(max_examples=300, deadline=None)
@given(stamp=stamps, frame_id=frames, joint_names=names,
       columns=st.tuples(st.lists(doubles, max_size=8), st.lists(doubles, max_size=8),
                         st.lists(doubles, max_size=8)))
def test_rclpy_serialized_joint_states_decode_to_the_same_fields(
        stamp, frame_id, joint_names, columns) -> None:
    msg = typed_joint_state(stamp, frame_id, joint_names, *(list(c) for c in columns))
    fields = decode_joint_state(serialize_message(msg))
    assert fields.stamp_ns == stamp
    assert fields.frame_id == frame_id
    assert fields.names == tuple(joint_names)
    for got, sent in zip((fields.position, fields.velocity, fields.effort), columns,
                         strict=True):
        assert got.dtype == np.float64 and got.tolist() == list(sent)


@settings(max_examples=300, deadline=None)
@given(stamp=stamps, frame_id=frames,
       position=st.lists(doubles, min_size=6, max_size=6),
       with_extras=st.booleans())
def test_encoded_joint_states_are_what_rclpy_reads_and_as_long(
        stamp, frame_id, position, with_extras) -> None:
    extras = (np.arange(6.0), -np.arange(6.0)) if with_extras else (None, None)
    raw = encode_joint_state(stamp, np.array(position), *extras, frame_id=frame_id)
    msg = deserialize_message(raw, JointState)
    assert stamp_of(msg) == stamp
    assert msg.header.frame_id == frame_id
    assert list(msg.name) == list(JOINT_NAMES)
    assert list(msg.position) == position
    expected = [list(e) for e in extras] if with_extras else [[], []]
    assert [list(msg.velocity), list(msg.effort)] == expected
    assert len(raw) == len(serialize_message(msg))


@settings(max_examples=300, deadline=None)
@given(stamp=stamps, frame_id=frames, values=st.lists(doubles, min_size=7, max_size=7))
def test_poses_round_trip_both_ways(stamp, frame_id, values) -> None:
    raw = encode_pose(stamp, np.array(values[:3]), np.array(values[3:]), frame_id=frame_id)
    msg = deserialize_message(raw, PoseStamped)
    p, o = msg.pose.position, msg.pose.orientation
    assert (stamp_of(msg), msg.header.frame_id) == (stamp, frame_id)
    assert [p.x, p.y, p.z, o.x, o.y, o.z, o.w] == values
    assert len(raw) == len(serialize_message(msg))
    fields = decode_pose(serialize_message(msg))
    assert (fields.stamp_ns, fields.frame_id, list(fields.values)) == (stamp, frame_id, values)


def test_non_finite_values_cross_unchanged_for_the_checks_to_refuse() -> None:
    position = np.array([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308])
    fields = decode_joint_state(encode_joint_state(5, position))
    assert np.array_equal(fields.position, position, equal_nan=True)
    assert math.copysign(1.0, fields.position[4]) == -1.0
    with pytest.raises(ContractError, match="non-finite"):
        from pccl_msgs_py.conversions import command_increment_from_fields

        command_increment_from_fields(fields.names, fields.position, 5, 0)


def test_the_typed_and_the_byte_paths_validate_alike() -> None:
    """Same message, same verdict: the byte path reuses the typed path's checks."""
    good = typed_joint_state(10, "", list(JOINT_NAMES), [0.1] * 6, [], [])
    reordered = typed_joint_state(11, "", list(reversed(JOINT_NAMES)), [0.1, 0.2, 0.3, 0.4,
                                                                        0.5, 0.6], [], [])
    from pccl_msgs_py.conversions import command_increment_from_fields

    for msg in (good, reordered):
        fields = decode_joint_state(serialize_message(msg))
        assert np.array_equal(command_increment_from_fields(fields.names, fields.position,
                                                            fields.stamp_ns, 0),
                              command_increment(msg, 0))
    bad_pose = PoseStamped()
    bad_pose.header.frame_id = BASE_FRAME
    bad_pose.pose.orientation.w = 2.0
    fields = decode_pose(serialize_message(bad_pose))
    for check in (lambda: pose_from_msg(bad_pose),
                  lambda: pose_from_values(fields.frame_id, fields.values)):
        with pytest.raises(ContractError, match="norm"):
            check()


@pytest.mark.parametrize("cut", [0, 3, 4, 11, 17, 40, 100, 215, 219])
def test_truncated_bytes_are_read_as_rclpy_reads_them_or_refused(cut: int) -> None:
    """Never a crash or a guess: what rclpy's deserializer refuses is a ContractError, and
    what it accepts (it reads a missing trailing count as empty) decodes alike."""
    raw = encode_joint_state(7, np.arange(6.0), np.ones(6), np.ones(6))[:cut]
    try:
        expected = deserialize_message(raw, JointState)
    except Exception:
        with pytest.raises(ContractError, match="not a valid sensor_msgs/JointState"):
            decode_joint_state(raw)
    else:
        fields = decode_joint_state(raw)
        assert fields.names == tuple(expected.name)
        assert fields.position.tolist() == list(expected.position)
        assert fields.effort.tolist() == list(expected.effort)
    pose_raw = encode_pose(7, np.zeros(3), np.array([0, 0, 0, 1.0]))[:cut // 4]
    with pytest.raises(ContractError, match="not a valid geometry_msgs/PoseStamped"):
        decode_pose(pose_raw)


def test_a_name_count_past_the_end_is_refused() -> None:
    raw = bytearray(encode_joint_state(7, np.zeros(6)))
    # the name count sits after encapsulation (4), stamp (8) and the empty frame id (5 + 3)
    struct.pack_into("<I", raw, 20, 2**31)
    with pytest.raises(ContractError):
        decode_joint_state(bytes(raw))


def test_another_encapsulation_goes_to_rclpys_deserializer() -> None:
    """Only little-endian XCDR1 takes the fast path; anything else is rclpy's to read."""
    raw = bytearray(encode_joint_state(7, np.arange(6.0)))
    raw[1] = 0x00  # big-endian CDR: the same bytes now mean other numbers
    try:
        expected = deserialize_message(bytes(raw), JointState)
    except Exception:
        with pytest.raises(ContractError):
            decode_joint_state(bytes(raw))
        return
    fields = decode_joint_state(bytes(raw))
    assert fields.names == tuple(expected.name)
    assert np.array_equal(fields.position, np.asarray(expected.position), equal_nan=True)


def test_a_negative_stamp_is_refused() -> None:
    with pytest.raises(ContractError, match="negative"):
        encode_joint_state(-1, np.zeros(6))
    with pytest.raises(ContractError, match="negative"):
        encode_pose(-1, np.zeros(3), np.array([0, 0, 0, 1.0]))
