"""The lockstep messages as serialized CDR bytes: the per-step path without message objects.

Every training step crosses the graph three times (``pccl/joint_increment``, then
``joint_states`` and ``pccl/ee_pose``). Building, converting and taking typed rclpy messages
cost ~130 us of each ~330 us bare round trip here (docs/benchmarks.md, "ROS lockstep"), so
the sim node and the agent publish these three as bytes (``Publisher.publish(bytes)``) and
read them with ``raw=True`` subscriptions. On the wire nothing changes: the bytes are the
standard sensor_msgs/JointState and geometry_msgs/PoseStamped in the encoding Fast DDS
itself uses, so ``ros2 topic echo``, rosbag2 and every typed subscriber see ordinary messages.

Encoding: XCDR1 little-endian (encapsulation ``00 01 00 00``), each primitive aligned to
its size counted from the end of the 4-byte encapsulation header. A decoder handles exactly
that and hands anything else (big-endian, XCDR2, a parse it cannot finish) to rclpy's own
``deserialize_message``, so an unusual publisher is slower, never misread. Decoding only
splits the bytes into fields; the checks (names, finiteness, frame, quaternion) are the
same functions the typed path uses (``pccl_msgs_py.conversions``).
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from pccl_msgs_py.contract import BASE_FRAME, JOINT_NAMES, ContractError

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
"""XCDR1 (PLAIN_CDR) little-endian, options 0: what Fast DDS writes on x86 and ARM."""

_STAMP = struct.Struct("<iI")
_UINT32 = struct.Struct("<I")
_POSE_VALUES = struct.Struct("<7d")


class JointStateFields(NamedTuple):
    """The parts of a sensor_msgs/JointState the contract reads."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    position: np.ndarray  # float64, as sent (no reordering, no checks)
    velocity: np.ndarray
    effort: np.ndarray


class PoseFields(NamedTuple):
    """The parts of a geometry_msgs/PoseStamped the contract reads."""

    stamp_ns: int
    frame_id: str
    values: tuple[float, ...]  # x, y, z, qx, qy, qz, qw as sent


# -- writing ---------------------------------------------------------------------------------
class _Writer:
    """Appends XCDR1 little-endian primitives, padding each to its alignment."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION_CDR_LE)

    def align(self, size: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % size)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.buf += _UINT32.pack(value)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.uint32(len(data))
        self.buf += data

    def doubles(self, count: int) -> int:
        """Reserve a ``sequence<double>`` of ``count``; returns where its values start."""
        self.uint32(count)
        self.align(8)
        start = len(self.buf)
        self.buf += b"\x00" * (8 * count)
        return start


class _Template(NamedTuple):
    buf: bytes
    doubles_at: tuple[int, ...]  # byte offset of each double sequence's first value


@lru_cache(maxsize=16)
def _joint_state_template(frame_id: str, names: tuple[str, ...],
                          counts: tuple[int, int, int]) -> _Template:
    w = _Writer()
    w.buf += _STAMP.pack(0, 0)
    w.string(frame_id)
    w.uint32(len(names))
    for name in names:
        w.string(name)
    offsets = tuple(w.doubles(count) for count in counts)
    return _Template(bytes(w.buf), offsets)


@lru_cache(maxsize=16)
def _pose_template(frame_id: str) -> _Template:
    w = _Writer()
    w.buf += _STAMP.pack(0, 0)
    w.string(frame_id)
    w.align(8)
    start = len(w.buf)
    w.buf += b"\x00" * (8 * 7)
    return _Template(bytes(w.buf), (start,))


def _put_stamp(buf: bytearray, stamp_ns: int) -> None:
    if stamp_ns < 0:
        raise ContractError(f"a stamp cannot be negative, got {stamp_ns} ns")
    _STAMP.pack_into(buf, 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def encode_joint_state(stamp_ns: int, position: np.ndarray,
                       velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                       names: tuple[str, ...] = JOINT_NAMES, frame_id: str = "") -> bytes:
    """A sensor_msgs/JointState as CDR bytes; velocity/effort absent = empty sequences."""
    columns = [np.asarray(position, dtype="<f8").reshape(-1)]
    for extra in (velocity, effort):
        columns.append(np.empty(0, dtype="<f8") if extra is None
                       else np.asarray(extra, dtype="<f8").reshape(-1))
    template = _joint_state_template(frame_id, tuple(names),
                                     tuple(len(c) for c in columns))
    buf = bytearray(template.buf)
    _put_stamp(buf, stamp_ns)
    for at, column in zip(template.doubles_at, columns, strict=True):
        buf[at:at + 8 * len(column)] = column.tobytes()
    return bytes(buf)


def encode_pose(stamp_ns: int, position: np.ndarray, quat_xyzw: np.ndarray,
                frame_id: str = BASE_FRAME) -> bytes:
    """A geometry_msgs/PoseStamped as CDR bytes (position (3,) m, quaternion xyzw (4,))."""
    template = _pose_template(frame_id)
    buf = bytearray(template.buf)
    _put_stamp(buf, stamp_ns)
    _POSE_VALUES.pack_into(buf, template.doubles_at[0], *(float(v) for v in position),
                           *(float(v) for v in quat_xyzw))
    return bytes(buf)


# -- reading ---------------------------------------------------------------------------------
class _Reader:
    """Reads XCDR1 little-endian primitives; any overrun raises ``struct.error``/IndexError."""

    def __init__(self, raw: bytes) -> None:
        self.raw = raw
        self.at = 4

    def align(self, size: int) -> None:
        self.at += -(self.at - 4) % size

    def stamp_ns(self) -> int:
        sec, nanosec = _STAMP.unpack_from(self.raw, self.at)
        self.at += 8
        return sec * 1_000_000_000 + nanosec

    def uint32(self) -> int:
        self.align(4)
        (value,) = _UINT32.unpack_from(self.raw, self.at)
        self.at += 4
        return value

    def string(self) -> str:
        length = self.uint32()
        end = self.at + length
        if length == 0 or end > len(self.raw) or self.raw[end - 1] != 0:
            raise IndexError("string runs past the message or lacks its terminator")
        text = self.raw[self.at:end - 1].decode("utf-8")
        self.at = end
        return text

    def doubles(self) -> np.ndarray:
        count = self.uint32()
        if count == 0:
            return np.empty(0)
        self.align(8)
        values = np.frombuffer(self.raw, dtype="<f8", count=count, offset=self.at)
        self.at += 8 * count
        return values.astype(np.float64)


@lru_cache(maxsize=1)
def _canonical_names_block() -> bytes:
    """The CDR of ``name = JOINT_NAMES`` (count + strings), valid at any 4-aligned start."""
    w = _Writer()
    w.uint32(len(JOINT_NAMES))
    for name in JOINT_NAMES:
        w.string(name)
    return bytes(w.buf[4:])


def _names(reader: _Reader) -> tuple[str, ...]:
    reader.align(4)
    block = _canonical_names_block()
    if reader.raw.startswith(block, reader.at):  # every message of our nodes and the UR driver
        reader.at += len(block)
        return JOINT_NAMES
    count = reader.uint32()
    if count > len(reader.raw):
        raise IndexError("name count larger than the message")
    return tuple(reader.string() for _ in range(count))


def decode_joint_state(raw: bytes) -> JointStateFields:
    """The fields of a serialized sensor_msgs/JointState; ContractError if it is not one."""
    if raw[:4] == ENCAPSULATION_CDR_LE:
        try:
            reader = _Reader(raw)
            stamp_ns = reader.stamp_ns()
            frame_id = reader.string()
            names = _names(reader)
            position, velocity, effort = reader.doubles(), reader.doubles(), reader.doubles()
            return JointStateFields(stamp_ns, frame_id, names, position, velocity, effort)
        except (struct.error, IndexError, ValueError):
            pass  # let rclpy's deserializer decide (and word the error)
    from pccl_msgs_py.conversions import stamp_to_ns  # rclpy types: only off the fast path

    msg = _deserialize(raw, "sensor_msgs/JointState")
    return JointStateFields(stamp_to_ns(msg.header.stamp), msg.header.frame_id, tuple(msg.name),
                            np.asarray(msg.position, dtype=np.float64),
                            np.asarray(msg.velocity, dtype=np.float64),
                            np.asarray(msg.effort, dtype=np.float64))


def decode_pose(raw: bytes) -> PoseFields:
    """The fields of a serialized geometry_msgs/PoseStamped; ContractError if it is not one."""
    if raw[:4] == ENCAPSULATION_CDR_LE:
        try:
            reader = _Reader(raw)
            stamp_ns = reader.stamp_ns()
            frame_id = reader.string()
            reader.align(8)
            values = _POSE_VALUES.unpack_from(raw, reader.at)
            if reader.at + _POSE_VALUES.size == len(raw):
                return PoseFields(stamp_ns, frame_id, values)
        except (struct.error, IndexError, ValueError):
            pass
    from pccl_msgs_py.conversions import stamp_to_ns  # rclpy types: only off the fast path

    msg = _deserialize(raw, "geometry_msgs/PoseStamped")
    p, o = msg.pose.position, msg.pose.orientation
    return PoseFields(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                      (p.x, p.y, p.z, o.x, o.y, o.z, o.w))


def _deserialize(raw: bytes, type_name: str):
    """rclpy's own deserializer (imported late: the fast path needs no rclpy)."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    msg_type = JointState if type_name == "sensor_msgs/JointState" else PoseStamped
    try:
        return deserialize_message(bytes(raw), msg_type)
    except Exception as exc:  # rclpy raises a bare RuntimeError-like _rclpy error
        raise ContractError(f"not a valid {type_name} ({len(raw)} bytes): {exc}") from exc
