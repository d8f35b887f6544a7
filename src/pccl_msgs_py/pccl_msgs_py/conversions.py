"""Message <-> numpy conversion with validation, shared by every node and client.

Everything that arrives from the graph is untrusted: each parser raises ContractError
with a sentence a user can act on, and never returns a partially valid value.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from pccl_msgs_py.contract import BASE_FRAME, JOINT_NAMES, ContractError, order_by_name

QUAT_NORM_TOLERANCE = 1e-3
"""How far from 1 a received quaternion's norm may be before it is refused."""


def stamp_to_ns(stamp: Time) -> int:
    """A builtin_interfaces/Time as integer nanoseconds (exact, orderable)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds as a builtin_interfaces/Time."""
    if ns < 0:
        raise ContractError(f"a stamp cannot be negative, got {ns} ns")
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def joint_state_msg(positions: np.ndarray, stamp: Time, velocities: np.ndarray | None = None,
                    efforts: np.ndarray | None = None) -> JointState:
    """A JointState in UR driver names for ``positions`` (6,) rad."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = ""
    msg.name = list(JOINT_NAMES)
    msg.position = [float(v) for v in positions]
    if velocities is not None:
        msg.velocity = [float(v) for v in velocities]
    if efforts is not None:
        msg.effort = [float(v) for v in efforts]
    return msg


def increment_msg(increment: np.ndarray, stamp: Time) -> JointState:
    """A ``pccl/joint_increment`` command for ``increment`` (6,) rad in JOINT_NAMES order."""
    return joint_state_msg(increment, stamp)


def joint_positions_from_msg(msg: JointState, what: str = "joint_states") -> np.ndarray:
    """The six positions of ``msg`` in JOINT_NAMES order (map by name, never by index)."""
    return order_by_name(list(msg.name), list(msg.position), what)


def increment_from_msg(msg: JointState) -> np.ndarray:
    """The increment (6,) rad of a ``pccl/joint_increment`` command, validated."""
    return increment_from_fields(list(msg.name), list(msg.position))


def increment_from_fields(names: list[str] | tuple[str, ...],
                          position: list[float] | np.ndarray) -> np.ndarray:
    """``increment_from_msg`` on a command's decoded fields (``pccl_msgs_py.wire``)."""
    if len(position) == 0:
        raise ContractError("pccl/joint_increment: 'position' is empty (increments go there)")
    return order_by_name(names, position, "pccl/joint_increment")


def command_increment(msg: JointState, last_stamp_ns: int) -> np.ndarray:
    """The increment of a ``pccl/joint_increment`` command that an arm may apply: valid by
    ``increment_from_msg`` and stamped after the last accepted command (lockstep)."""
    return command_increment_from_fields(list(msg.name), list(msg.position),
                                         stamp_to_ns(msg.header.stamp), last_stamp_ns)


def command_increment_from_fields(names: list[str] | tuple[str, ...],
                                  position: list[float] | np.ndarray, stamp_ns: int,
                                  last_stamp_ns: int) -> np.ndarray:
    """``command_increment`` on a command's decoded fields (``pccl_msgs_py.wire``)."""
    increment = increment_from_fields(names, position)
    if stamp_ns <= last_stamp_ns:
        raise ContractError(f"stale or repeated stamp {stamp_ns} ns (last accepted "
                            f"{last_stamp_ns} ns): every command needs a newer stamp")
    return increment


def pose_msg(position: np.ndarray, quat_xyzw: np.ndarray, stamp: Time,
             frame_id: str = BASE_FRAME) -> PoseStamped:
    """A PoseStamped from a position (3,) m and a unit quaternion (4,) in xyzw order."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p = msg.pose.position
    p.x, p.y, p.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    return msg


def pose_from_msg(msg: PoseStamped, expected_frame: str = BASE_FRAME,
                  what: str = "pose") -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), unit quaternion xyzw (4,)) of ``msg``, validated.

    Refuses another frame than ``expected_frame`` (this stack does no TF lookups), any
    non-finite value, and a quaternion whose norm is off 1 by more than
    QUAT_NORM_TOLERANCE; a nearly unit quaternion is renormalised (one within 1e-12
    of unit is returned untouched, so FK poses cross the graph bit-identically).
    """
    p, o = msg.pose.position, msg.pose.orientation
    return pose_from_values(msg.header.frame_id, (p.x, p.y, p.z, o.x, o.y, o.z, o.w),
                            expected_frame, what)


def pose_from_values(frame_id: str, values: tuple[float, ...] | list[float],
                     expected_frame: str = BASE_FRAME, what: str = "pose"
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``pose_from_msg`` on a pose's decoded fields: ``values`` = x, y, z, qx, qy, qz, qw."""
    if frame_id != expected_frame:
        raise ContractError(
            f"{what}: frame_id '{frame_id}' is not '{expected_frame}'; "
            f"transform the pose into '{expected_frame}' before sending it"
        )
    values = tuple(float(v) for v in values)  # plain floats: this runs every step
    position = np.array(values[:3], dtype=np.float64)
    quat = np.array(values[3:], dtype=np.float64)
    if not all(map(math.isfinite, values)):
        raise ContractError(f"{what}: non-finite values in position {position} or "
                            f"orientation {quat}")
    norm = math.sqrt(values[3] ** 2 + values[4] ** 2 + values[5] ** 2 + values[6] ** 2)
    if not math.isclose(norm, 1.0, abs_tol=QUAT_NORM_TOLERANCE):
        raise ContractError(f"{what}: orientation quaternion has norm {norm:.6f}, not 1")
    if abs(norm - 1.0) > 1e-12:  # leave an exactly-unit quaternion bit-identical
        quat = quat / norm
    return position, quat
