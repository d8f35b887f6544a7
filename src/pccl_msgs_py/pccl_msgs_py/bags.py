"""Recordings of the contract topics as rosbag2 MCAP folders, written and read without ROS.

What a run did is worth keeping in the format every ROS tool reads: ``ros2 bag info`` and
``ros2 bag play``, Foxglove, and this stack's ``viewer --bag``. ``rosbags`` serializes the
standard message types itself (CDR, as the DDS wire does), so evaluation in process and a
pip install without ``ros2 bag`` record the same bag a ROS graph would.

A bag holds, with the contract's names (absolute, under the namespace):

================================  ==============================  =========================
topic                             type                            what
================================  ==============================  =========================
``joint_states``                  sensor_msgs/JointState          each arm state
``pccl/ee_pose``                  geometry_msgs/PoseStamped       tool0 of that state
``pccl/goal``                     geometry_msgs/PoseStamped       each goal
``pccl/joint_increment``          sensor_msgs/JointState          each command
``pccl/epsilon``                  std_msgs/Float64                the precision in force
``pccl/reach_result``             diagnostic_msgs/DiagnosticStatus  each goal's outcome
================================  ==============================  =========================

A message's bag time and its header stamp are the same nanoseconds: the episode's time
(evaluation in process) or the clock the message was seen at (a live graph).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pccl_msgs_py.contract import (
    BASE_FRAME,
    EE_POSE_TOPIC,
    EPSILON_TOPIC,
    GOAL_TOPIC,
    JOINT_INCREMENT_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    REACH_RESULT_TOPIC,
)

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
FLOAT64 = "std_msgs/msg/Float64"
DIAGNOSTIC_STATUS = "diagnostic_msgs/msg/DiagnosticStatus"

RECORDED = {
    JOINT_STATES_TOPIC: JOINT_STATE,
    EE_POSE_TOPIC: POSE_STAMPED,
    GOAL_TOPIC: POSE_STAMPED,
    JOINT_INCREMENT_TOPIC: JOINT_STATE,
    EPSILON_TOPIC: FLOAT64,
    REACH_RESULT_TOPIC: DIAGNOSTIC_STATUS,
}
"""Contract topic (relative name) -> the message type a bag stores it as."""

LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2}
"""diagnostic_msgs/DiagnosticStatus levels by name."""


class BagError(ValueError):
    """A bag that cannot be written or read; the message says which path and why."""


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def topic_name(namespace: str, relative: str) -> str:
    """The absolute name a relative contract topic has under ``namespace`` ('' = root)."""
    ns = namespace.strip("/")
    return f"/{ns}/{relative}" if ns else f"/{relative}"


def check_new_bag(path: str | Path) -> Path:
    """``path`` as a place a new recording may go (absent, or an empty folder, inside an
    existing folder), or BagError saying why not. Commands call it before any work, so a
    bad path costs nothing."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise BagError(f"{path} already exists and is not an empty folder: name a new folder "
                       "for the recording")
    if not path.parent.is_dir():
        raise BagError(f"cannot record into {path}: {path.parent} is not a folder")
    return path


class BagWriter:
    """Writes contract messages into a new rosbag2 folder (MCAP storage).

    ``path`` must not exist yet or be an empty folder: a recording never mixes into or
    overwrites another one. Use as a context manager, or call :meth:`close`; a bag that
    was never closed has no ``metadata.yaml`` and ``ros2 bag`` will not open it.
    """

    def __init__(self, path: str | Path, namespace: str = "") -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = check_new_bag(path)
        if self.path.exists():
            self.path.rmdir()  # empty (checked): rosbags creates the folder itself
        self._store = _typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot record into {self.path}: {exc}") from exc
        self._connections = {
            relative: self._writer.add_connection(topic_name(namespace, relative), msgtype,
                                                  typestore=self._store)
            for relative, msgtype in RECORDED.items()}
        self._types = self._store.types
        self.count = 0
        self.closed = False

    # -- one method per topic -----------------------------------------------------------------
    def joint_state(self, t_ns: int, positions: np.ndarray,
                    velocities: np.ndarray | None = None) -> None:
        """An arm state: six joint angles (rad) in JOINT_NAMES order."""
        self._write(JOINT_STATES_TOPIC, t_ns, self._joint_msg(t_ns, positions, velocities))

    def command(self, t_ns: int, increment: np.ndarray) -> None:
        """A ``pccl/joint_increment`` command: six increments (rad)."""
        self._write(JOINT_INCREMENT_TOPIC, t_ns, self._joint_msg(t_ns, increment, None))

    def tool_pose(self, t_ns: int, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """tool0 in ``base_link``."""
        self._write(EE_POSE_TOPIC, t_ns, self._pose_msg(t_ns, position, quat_xyzw))

    def goal(self, t_ns: int, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """A goal pose in ``base_link``."""
        self._write(GOAL_TOPIC, t_ns, self._pose_msg(t_ns, position, quat_xyzw))

    def epsilon(self, t_ns: int, value: float) -> None:
        """The precision goals are reached for from now on."""
        self._write(EPSILON_TOPIC, t_ns, self._types[FLOAT64](data=float(value)))

    def reach_result(self, t_ns: int, severity: str, message: str, values: dict[str, str],
                     name: str = "") -> None:
        """One goal's outcome, as ``serve`` publishes it (``severity`` OK, WARN or ERROR)."""
        t = self._types
        msg = t[DIAGNOSTIC_STATUS](
            level=LEVELS[severity], name=name, message=message,
            hardware_id="",
            values=[t["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])
        self._write(REACH_RESULT_TOPIC, t_ns, msg)

    def close(self) -> None:
        """Finish the bag (writes ``metadata.yaml``); safe to call twice."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def finish(self) -> str:
        """Close the bag; what a command tells its user about it: how much is in it, where,
        and how to play it back."""
        self.close()
        return (f"{self.count} messages in {self.path}; play it back with: viewer --bag "
                f"{self.path}")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals -------------------------------------------------------------------------
    def _header(self, t_ns: int, frame_id: str) -> Any:
        t = self._types
        stamp = t["builtin_interfaces/msg/Time"](sec=int(t_ns // 1_000_000_000),
                                                 nanosec=int(t_ns % 1_000_000_000))
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def _joint_msg(self, t_ns: int, values: np.ndarray, velocities: np.ndarray | None) -> Any:
        empty = np.zeros(0, dtype=np.float64)
        return self._types[JOINT_STATE](
            header=self._header(t_ns, ""), name=list(JOINT_NAMES),
            position=np.asarray(values, dtype=np.float64).reshape(len(JOINT_NAMES)),
            velocity=empty if velocities is None else np.asarray(velocities, dtype=np.float64),
            effort=empty)

    def _pose_msg(self, t_ns: int, position: np.ndarray, quat_xyzw: np.ndarray) -> Any:
        t = self._types
        p = [float(v) for v in position]
        q = [float(v) for v in quat_xyzw]
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
        return t[POSE_STAMPED](header=self._header(t_ns, BASE_FRAME), pose=pose)

    def _write(self, relative: str, t_ns: int, msg: Any) -> None:
        if self.closed:
            raise BagError(f"{self.path} is closed")
        if t_ns < 0:
            raise BagError(f"a bag time cannot be negative, got {t_ns} ns")
        data = self._store.serialize_cdr(msg, RECORDED[relative])
        self._writer.write(self._connections[relative], int(t_ns), data)
        self.count += 1


# -- reading --------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagMessage:
    """One message of a bag: its relative contract topic, bag time and decoded fields."""

    topic: str  # relative contract name, e.g. "joint_states"
    t_ns: int
    fields: dict[str, Any] = field(default_factory=dict)


def _bag_folder(path: Path) -> Path:
    """The rosbag2 folder ``path`` names: the folder itself, or the one an ``.mcap`` is in."""
    if not path.exists():
        raise BagError(f"{path}: no such file or folder")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path} is not an .mcap file")
        with path.open("rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise BagError(f"{path} is not an MCAP file (its first bytes are not MCAP's)")
        return path.parent if (path.parent / "metadata.yaml").is_file() else path
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 folder (no metadata.yaml)")
    return path


def read_bag(path: str | Path) -> Iterator[BagMessage]:
    """The contract messages of the bag at ``path`` (its folder or its ``.mcap``), in time
    order. Topics are matched by their last components, so a namespaced bag reads the
    same; other topics are skipped. Raises BagError for a path that holds no bag."""
    from rosbags.highlevel import AnyReader

    folder = _bag_folder(Path(path))
    relative_of = {}
    try:
        with AnyReader([folder], default_typestore=_typestore()) as reader:
            for conn in reader.connections:
                for relative, msgtype in RECORDED.items():
                    if conn.topic.endswith("/" + relative) and conn.msgtype == msgtype:
                        relative_of[conn.id] = relative
            wanted = [c for c in reader.connections if c.id in relative_of]
            for conn, t_ns, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                yield BagMessage(relative_of[conn.id], int(t_ns), _fields(msg))
    except BagError:
        raise
    except Exception as exc:  # rosbags raises its own error types and plain ones alike
        raise BagError(f"cannot read {path}: {exc}") from exc


def _fields(msg: Any) -> dict[str, Any]:
    """The fields the viewer and tests use, as plain Python values."""
    kind = type(msg).__name__
    if kind == "sensor_msgs__msg__JointState":
        return {"name": list(msg.name), "position": [float(v) for v in msg.position]}
    if kind == "geometry_msgs__msg__PoseStamped":
        p, o = msg.pose.position, msg.pose.orientation
        return {"frame_id": msg.header.frame_id, "position": [p.x, p.y, p.z],
                "quat_xyzw": [o.x, o.y, o.z, o.w]}
    if kind == "std_msgs__msg__Float64":
        return {"data": float(msg.data)}
    if kind == "diagnostic_msgs__msg__DiagnosticStatus":
        return {"level": int(msg.level), "message": msg.message,
                "values": {kv.key: kv.value for kv in msg.values}}
    return {}
