"""The real sim_node over DDS: lockstep answers, refusals, clamping, parameters, namespace.

Each test starts ``python -m pccl_sim_bridge.sim_node`` on its own ROS domain (the
``ros_domain`` fixture) and drives it from an rclpy client with its own Context and an
EventsExecutor, spun from this thread only. Every wait is bounded; ``node_processes`` always
ends the node. Idle publishing is off, so every ``joint_states`` message is an answer.
"""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Callable

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from pccl_msgs_py.contract import (
    ARM_STATUS_TOPIC,
    EE_POSE_TOPIC,
    JOINT_INCREMENT_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    MAX_STEP_RAD,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    RESET_SERVICE,
)
from pccl_msgs_py.conversions import (
    joint_positions_from_msg,
    ns_to_stamp,
    pose_from_msg,
    stamp_to_ns,
)
from pccl_msgs_py.qos import LOCKSTEP_QOS, STATUS_QOS
from pccl_msgs_py.spinning import make_executor, spin_until
from pccl_sim_bridge.kinematics import UR5eKinematics

pytestmark = pytest.mark.ros

MODULE = "pccl_sim_bridge.sim_node"
KINEMATIC_ARGS = ("--ros-args", "-p", "mode:=kinematic", "-p", "idle_publish_hz:=0.0")
DISCOVERY_TIMEOUT_S = 20.0
ANSWER_TIMEOUT_S = 5.0
WARMUP_TRY_S = 1.0
SILENCE_S = 0.3
"""How long a refused command is watched for an (unwanted) answer."""
LO, HI = POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1]

KIN = UR5eKinematics()


def integrate(q: np.ndarray, increment: np.ndarray) -> np.ndarray:
    """What the contract says a step does: cut to +-max_step, clamp into the limits."""
    return np.clip(q + np.clip(increment, -MAX_STEP_RAD, MAX_STEP_RAD), LO, HI)


class SimClient:
    """The agent's side of the arm contract, in its own rclpy Context."""

    def __init__(self, proc: subprocess.Popen, namespace: str = "") -> None:
        self.proc = proc
        self.context = Context()
        rclpy.init(context=self.context)  # after ros_domain set ROS_DOMAIN_ID
        self.node = rclpy.create_node("sim_node_test_client", namespace=namespace,
                                      context=self.context)
        self.executor = make_executor(self.node, context=self.context)
        self.cmd_pub = self.node.create_publisher(JointState, JOINT_INCREMENT_TOPIC,
                                                  LOCKSTEP_QOS)
        self.joints: list[JointState] = []
        self.poses: list[PoseStamped] = []
        self.status: list[DiagnosticStatus] = []
        self.joint_sub = self.node.create_subscription(
            JointState, JOINT_STATES_TOPIC, self.joints.append, LOCKSTEP_QOS)
        self.pose_sub = self.node.create_subscription(
            PoseStamped, EE_POSE_TOPIC, self.poses.append, LOCKSTEP_QOS)
        self.status_sub = self.node.create_subscription(
            DiagnosticStatus, ARM_STATUS_TOPIC, self.status.append, STATUS_QOS)
        self.reset_cli = self.node.create_client(Trigger, RESET_SERVICE)
        self.next_stamp_ns = 1_000_000_000
        self.last_sent_ns = 0

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- waiting -------------------------------------------------------------------------
    def spin_until(self, cond: Callable[[], bool], what: str, timeout: float) -> None:
        """Spin until ``cond()``; fail with ``what`` at the deadline or if the node died."""
        deadline = time.monotonic() + timeout
        while not cond():
            self._check_alive(what)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                pytest.fail(f"timed out after {timeout} s waiting for {what}")
            spin_until(self.executor, cond, min(0.2, remaining))

    def spin_for(self, seconds: float) -> None:
        spin_until(self.executor, lambda: False, seconds)

    def _check_alive(self, what: str) -> None:
        if self.proc.poll() is not None:
            _, err = self.proc.communicate(timeout=5)
            pytest.fail(f"sim_node exited (rc {self.proc.returncode}) before {what}:\n{err}")

    def wait_for_discovery(self) -> None:
        self.spin_until(
            lambda: (self.reset_cli.service_is_ready()
                     and self.cmd_pub.get_subscription_count() >= 1
                     and self.joint_sub.get_publisher_count() >= 1
                     and self.pose_sub.get_publisher_count() >= 1
                     and self.status_sub.get_publisher_count() >= 1),
            "discovery of sim_node (reset service, topics)", DISCOVERY_TIMEOUT_S)

    # -- the contract --------------------------------------------------------------------
    def reset(self) -> None:
        future = self.reset_cli.call_async(Trigger.Request())
        self.spin_until(future.done, "the reset answer", ANSWER_TIMEOUT_S)
        response = future.result()
        assert response is not None and response.success, response

    def fresh_stamp(self) -> Time:
        self.next_stamp_ns += 1_000_000
        return ns_to_stamp(self.next_stamp_ns)

    def send(self, increment: np.ndarray | list, names: list[str] | None = None,
             stamp: Time | None = None) -> int:
        msg = JointState()
        msg.header.stamp = stamp if stamp is not None else self.fresh_stamp()
        msg.name = list(JOINT_NAMES if names is None else names)
        msg.position = [float(v) for v in increment]
        self.cmd_pub.publish(msg)
        self.last_sent_ns = stamp_to_ns(msg.header.stamp)
        return self.last_sent_ns

    def answer(self, stamp_ns: int, timeout: float = ANSWER_TIMEOUT_S
               ) -> tuple[JointState, PoseStamped] | None:
        """The joint state and pose that carry ``stamp_ns``, or None after ``timeout``."""
        def find() -> tuple[JointState, PoseStamped] | None:
            js = [m for m in self.joints if stamp_to_ns(m.header.stamp) == stamp_ns]
            ps = [m for m in self.poses if stamp_to_ns(m.header.stamp) == stamp_ns]
            return (js[0], ps[0]) if js and ps else None

        deadline = time.monotonic() + timeout
        while (found := find()) is None and time.monotonic() < deadline:
            self._check_alive(f"the answer to stamp {stamp_ns}")
            spin_until(self.executor, lambda: find() is not None,
                       min(0.2, deadline - time.monotonic()))
        return found

    def step(self, increment: np.ndarray | list, names: list[str] | None = None
             ) -> tuple[JointState, PoseStamped]:
        """Send one command and return its answer; checks the answer is exactly one pair."""
        n_joints, n_poses = len(self.joints), len(self.poses)
        stamp_ns = self.send(increment, names)
        found = self.answer(stamp_ns)
        assert found is not None, f"no answer to stamp {stamp_ns} in {ANSWER_TIMEOUT_S} s"
        self.spin_until(lambda: len(self.joints) > n_joints and len(self.poses) > n_poses,
                        "the answer", ANSWER_TIMEOUT_S)
        new = self.joints[n_joints:] + self.poses[n_poses:]
        assert len(new) == 2, [stamp_to_ns(m.header.stamp) for m in new]
        assert all(stamp_to_ns(m.header.stamp) == stamp_ns for m in new)
        return found

    def warm_up(self) -> None:
        """First exchange after matching may be lost (GOTCHAS): retry a zero increment."""
        for _ in range(int(DISCOVERY_TIMEOUT_S / WARMUP_TRY_S)):
            if self.answer(self.send(np.zeros(6)), timeout=WARMUP_TRY_S) is not None:
                return
        pytest.fail("sim_node never answered a command")


@pytest.fixture
def start_client(ros_domain, node_processes):
    """``start_client(*node_args, namespace=...)``: node started, client discovered + warm."""
    clients: list[SimClient] = []

    def start(*args: str, namespace: str = "") -> SimClient:
        proc = node_processes.start(MODULE, *args)
        client = SimClient(proc, namespace)
        clients.append(client)
        client.wait_for_discovery()
        client.warm_up()
        return client

    yield start
    for client in clients:
        client.close()


def check_answer(js: JointState, ps: PoseStamped, expected: np.ndarray,
                 atol: float = 1e-12) -> np.ndarray:
    q = joint_positions_from_msg(js)
    np.testing.assert_allclose(q, expected, rtol=0, atol=atol)
    position, quat = pose_from_msg(ps)
    fk = KIN.fk(q)
    np.testing.assert_allclose(position, fk.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(quat, fk.quat_xyzw, rtol=0, atol=1e-9)
    assert list(js.name) == list(JOINT_NAMES)
    return q


def new_status(client: SimClient, count_before: int, stamp_ns: int) -> DiagnosticStatus:
    client.spin_until(lambda: any(_stamp_of(s) == stamp_ns for s in client.status[count_before:]),
                      f"a DiagnosticStatus for stamp {stamp_ns}", ANSWER_TIMEOUT_S)
    return next(s for s in client.status[count_before:] if _stamp_of(s) == stamp_ns)


def _stamp_of(status: DiagnosticStatus) -> int | None:
    values = {kv.key: kv.value for kv in status.values}
    return int(values["stamp_ns"]) if "stamp_ns" in values else None


def _moved(status: DiagnosticStatus) -> str:
    return {kv.key: kv.value for kv in status.values}["moved"]


def refuse(client: SimClient, kind: str) -> None:
    """Send one bad command of ``kind``; assert no answer, a status, and no movement."""
    good_names = list(JOINT_NAMES)
    n_joints, n_poses, n_status = len(client.joints), len(client.poses), len(client.status)
    last_good = client.last_sent_ns
    if kind == "nan":
        stamp = client.send([0.1, math.nan, 0, 0, 0, 0])
    elif kind == "inf":
        stamp = client.send([0, 0, -math.inf, 0, 0, 0])
    elif kind == "five joints":
        stamp = client.send([0.1] * 5, good_names[:5])
    elif kind == "unknown name":
        stamp = client.send([0.1] * 6, [*good_names[:5], "gripper_joint"])
    elif kind == "duplicate name":
        stamp = client.send([0.1] * 6, [*good_names[:5], good_names[0]])
    elif kind == "stale stamp":
        stamp = client.send([0.1] * 6, stamp=ns_to_stamp(last_good - 500_000))
    elif kind == "repeated stamp":
        stamp = client.send([0.1] * 6, stamp=ns_to_stamp(last_good))
    elif kind == "empty position":
        stamp = client.send([], good_names)
    elif kind == "seven values":
        stamp = client.send([0.1] * 7, [*good_names, "gripper_joint"])
    else:
        raise AssertionError(kind)
    status = new_status(client, n_status, stamp)
    assert status.level == DiagnosticStatus.WARN
    assert "refused" in status.message and _moved(status) == "false", status
    client.spin_for(SILENCE_S)
    assert len(client.joints) == n_joints, f"{kind}: got a joint_states answer"
    assert len(client.poses) == n_poses, f"{kind}: got an ee_pose answer"
    if kind in ("stale stamp", "repeated stamp"):
        client.last_sent_ns = last_good
        client.next_stamp_ns = max(client.next_stamp_ns, last_good)


BAD_KINDS = ("nan", "inf", "five joints", "unknown name", "duplicate name", "stale stamp",
             "repeated stamp", "empty position", "seven values")


def test_kinematic_lockstep_refusals_and_clamping(start_client) -> None:
    client = start_client(*KINEMATIC_ARGS)
    client.reset()
    expected = np.array(PAPER_INITIAL_POSE)
    rng = np.random.default_rng(0)
    bad_at = {5 + 10 * i: kind for i, kind in enumerate(BAD_KINDS)}
    limit_hits = 0
    for k in range(100):
        if k in bad_at:
            refuse(client, bad_at[k])  # the next good step checks that nothing moved
        increment = rng.uniform(-1, 1, 6) * MAX_STEP_RAD
        if k % 2:  # shuffled names: mapped by name, never by index
            order = rng.permutation(6)
            names = [JOINT_NAMES[i] for i in order]
            js, ps = client.step(increment[order], names)
        else:
            js, ps = client.step(increment)
        raw = expected + increment
        limit_hits += int(np.any((raw < LO) | (raw > HI)))
        expected = integrate(expected, increment)
        check_answer(js, ps, expected)
    assert limit_hits > 0, "the random walk never reached a limit: clamping not exercised"

    # An oversized increment is clamped to max_step, answered, and reported once.
    client.reset()
    expected = np.array(PAPER_INITIAL_POSE)
    n_status = len(client.status)
    increment = np.array([2.0, -2.0, 1.0, -0.1, 0.0, 100.0])
    js, ps = client.step(increment)
    q = check_answer(js, ps, integrate(expected, increment))
    np.testing.assert_allclose(q - expected, [MAX_STEP_RAD, -MAX_STEP_RAD, MAX_STEP_RAD, -0.1,
                                              0.0, MAX_STEP_RAD], rtol=0, atol=1e-12)
    status = new_status(client, n_status, client.last_sent_ns)
    assert status.level == DiagnosticStatus.WARN and "clamped" in status.message
    assert _moved(status) == "true"

    # Reset answers with the initial pose on joint_states and ee_pose.
    n_joints = len(client.joints)
    client.reset()
    client.spin_until(lambda: len(client.joints) > n_joints, "the reset's joint_states", 5.0)
    np.testing.assert_array_equal(joint_positions_from_msg(client.joints[-1]),
                                  PAPER_INITIAL_POSE)


def test_dynamic_mode_steps(start_client) -> None:
    # Integer values for float parameters are accepted (coerced), not a type-mismatch crash.
    client = start_client("--ros-args", "-p", "mode:=dynamic", "-p", "idle_publish_hz:=0",
                          "-p", "control_period:=1")
    client.reset()
    expected = np.array(PAPER_INITIAL_POSE)
    rng = np.random.default_rng(1)
    for _ in range(10):
        increment = rng.uniform(-0.3, 0.3, 6)
        js, ps = client.step(increment)
        expected = integrate(expected, increment)
        check_answer(js, ps, expected, atol=1e-3 + 1e-6)  # settle_position_tol
        assert np.max(np.abs(js.velocity)) <= 0.02 + 1e-9  # settle_velocity_tol
        assert len(js.effort) == 6


def test_namespace_puts_the_contract_under_it(start_client) -> None:
    client = start_client("--namespace", "/arm2", *KINEMATIC_ARGS, namespace="/arm2")
    client.reset()
    js, ps = client.step(np.full(6, 0.1))
    check_answer(js, ps, integrate(np.array(PAPER_INITIAL_POSE), np.full(6, 0.1)))
    node = client.node
    for topic in (JOINT_STATES_TOPIC, EE_POSE_TOPIC, ARM_STATUS_TOPIC):
        assert node.count_publishers(f"/arm2/{topic}") == 1, topic
        assert node.count_publishers(f"/{topic}") == 0, topic
    assert node.count_subscribers(f"/arm2/{JOINT_INCREMENT_TOPIC}") == 1
    assert node.count_subscribers(f"/{JOINT_INCREMENT_TOPIC}") == 0
    services = {name for name, _ in node.get_service_names_and_types()}
    assert f"/arm2/{RESET_SERVICE}" in services
    assert f"/{RESET_SERVICE}" not in services


def test_invalid_parameters_exit_2_naming_the_parameter(ros_domain, node_processes) -> None:
    """Bad values and bad types: each node refuses to start (processes run in parallel)."""
    cases = {
        "mode": ("-p", "mode:=bogus"),
        "control_period": ("-p", "control_period:=0.01"),
        "idle_publish_hz": ("-p", "idle_publish_hz:=-1.0"),
        "servo_kp": ("-p", "servo_kp:=[1.0, 2.0]"),
        "timestep": ("-p", "timestep:=fast"),
    }
    procs = {name: node_processes.start(MODULE, "--ros-args", *args)
             for name, args in cases.items()}
    for name, proc in procs.items():
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail(f"sim_node with a bad '{name}' did not exit")
        assert proc.returncode == 2, f"{name}: rc {proc.returncode}\n{err}"
        assert name in err, f"{name} not named on stderr:\n{err}"
