"""The real ur_bridge_node over DDS, against a fake UR driver: contract, safety, refusals.

Each test starts ``python -m pccl_sim_bridge.ur_bridge_node`` in a namespace on its own ROS
domain. The driver side is ``fake_ur_driver.FakeUrDriver`` in this process, spun by the same
EventsExecutor (one thread) as the agent-side client (``SimClient`` from test_sim_node, the
same contract client the sim is tested with). The fake follows each trajectory exactly, so the
expected answers are the core's ``SafetyEnvelope`` predictions, to the bit. Moves are made fast
(3 rad/s) so the whole file stays within seconds; idle publishing is off, so every
``joint_states`` message is an answer.

Isolation: a test's domain is one of a window of ten (conftest) that other graphs on the machine
may also use (a training run's sim_node publishes ``/joint_states``), so the fake driver and the
bridge live under names unique to this test process: the bridge never hears another arm's
``joint_states`` and the fake never talks to anyone else's agent.

Timing under load (CI: two cores, other jobs): the fake driver and the client share this
process, so it can stall. Timing claims are measured against what the fake recorded
(``FakeUrDriver.moves``: when a trajectory arrived, from where, when its goal was reached) and
against physical lower bounds (a move, a watchdog or a timeout cannot end early); upper bounds
are generous, since load only slows things down. Waits are for events, not fixed sleeps, where
the event is observable.
"""

from __future__ import annotations

import os
import re
import subprocess
import time

import numpy as np
import pytest
import rclpy
from fake_ur_driver import ROS_INITIAL_POSITIONS, FakeUrDriver
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from test_sim_node import SimClient, check_answer, new_status, refuse

from pccl_msgs_py.contract import JOINT_NAMES, MAX_STEP_RAD, PAPER_INITIAL_POSE
from pccl_msgs_py.conversions import joint_positions_from_msg
from pccl_msgs_py.spinning import make_executor, spin_until
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.ur_bridge_core import SafetyEnvelope, UrBridgeConfig, move_duration

pytestmark = pytest.mark.ros

MODULE = "pccl_sim_bridge.ur_bridge_node"
NS = f"/pccl_arm_{os.getpid()}"
DRIVER_NS = f"/fake_ur_{os.getpid()}"
"""Names no other graph on a shared domain uses (see the module docstring)."""
SPEED, ACCEL = 3.0, 60.0
FAST = ("-p", f"driver_namespace:={DRIVER_NS}",
        "-p", f"max_joint_speed:={SPEED}", "-p", f"max_joint_acceleration:={ACCEL}",
        "-p", "idle_publish_hz:=0.0", "-p", "state_timeout_s:=2.0",
        "-p", "speed_scaling_timeout_s:=2.0")
"""Fast moves, no idle states; a test process stalled by a loaded machine (the fake driver
runs in it) must not make the driver's state (joints, speed scaling) look stale."""
SETTLE_S = 0.5
"""Time for the bridge to see a change of the fake driver's state (latched or 200 Hz)."""
ANSWER_TIMEOUT_S = 5.0
KIN = UR5eKinematics()
Q0 = np.array(PAPER_INITIAL_POSE)


def _list(values) -> str:
    return "[" + ",".join(repr(float(v)) for v in values) + "]"


class BridgeClient(SimClient):
    """The contract client plus the fake driver, in one context and one executor."""

    def __init__(self, proc: subprocess.Popen, fake_params: dict) -> None:
        super().__init__(proc, NS)
        self.fake = FakeUrDriver(namespace=DRIVER_NS, context=self.context, **fake_params)
        self.executor.add_node(self.fake)

    def close(self) -> None:
        self.executor.remove_node(self.fake)
        self.fake.destroy_node()
        super().close()

    def _check_alive(self, what: str) -> None:
        if self.proc.poll() is not None:
            _, err = self.proc.communicate(timeout=5)
            pytest.fail(f"ur_bridge_node exited (rc {self.proc.returncode}) before {what}:\n"
                        f"{err}")

    def call_reset(self) -> Trigger.Response:
        future = self.reset_cli.call_async(Trigger.Request())
        self.spin_until(future.done, "the reset answer", 15.0)
        return future.result()

    def refused(self, increment, expect: str) -> None:
        """Send ``increment``; assert a refusal naming ``expect``, no answer, no trajectory."""
        n_status, n_joints, n_traj = len(self.status), len(self.joints), len(
            self.fake.trajectories)
        last_accepted = self.last_sent_ns
        stamp = self.send(increment)
        self.last_sent_ns = last_accepted  # a refused stamp is not "used" (as in the sim)
        status = new_status(self, n_status, stamp)
        values = {kv.key: kv.value for kv in status.values}
        assert "refused" in status.message and values["moved"] == "false", status.message
        assert expect in status.message, status.message
        self.spin_for(0.3)
        assert len(self.joints) == n_joints, "a refused command was answered"
        assert len(self.fake.trajectories) == n_traj, "a refused command reached the driver"


@pytest.fixture
def start_bridge(ros_domain, node_processes):
    """``start_bridge(*ros_params, fake={...}, warm=True)``: bridge + fake driver + client."""
    clients: list[BridgeClient] = []

    def start(*params: str, fake: dict | None = None, warm: bool = True) -> BridgeClient:
        proc = node_processes.start(MODULE, "--namespace", NS, "--ros-args", *FAST, *params)
        client = BridgeClient(proc, fake or {})
        clients.append(client)
        client.wait_for_discovery()
        if warm:
            client.warm_up()
        return client

    yield start
    for client in clients:
        client.close()


def last_trajectory_point(client: BridgeClient):
    _, msg = client.fake.trajectories[-1]
    assert len(msg.points) == 1
    return msg, msg.points[0]


def seconds(duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def wait_until_at_rest(client: BridgeClient, what: str, timeout: float = 5.0) -> np.ndarray:
    """Spin until the fake arm has finished its move; its position."""
    client.spin_until(lambda: not client.fake.moving, what, timeout)
    return client.fake.position


def test_lockstep_limits_workspace_and_refusals(start_bridge) -> None:
    initial = Q0.copy()
    initial[0] = -3.0  # shoulder_pan 0.14 rad from the bridge's -pi: the walk clamps there
    params = ("-p", f"initial_pose:={_list(initial)}",
              "-p", "workspace_min:=[-0.95,-0.95,0.85]")  # tool0 may not sink below 0.85 m
    client = start_bridge(*params)
    env = SafetyEnvelope(UrBridgeConfig(initial_pose=tuple(initial),
                                        workspace_min=(-0.95, -0.95, 0.85),
                                        max_joint_speed=SPEED, max_joint_acceleration=ACCEL),
                         KIN)

    # Reset: a trajectory to the initial pose timed by the max joint speed, answered once there.
    start = client.fake.position
    np.testing.assert_allclose(start, ROS_INITIAL_POSITIONS)
    response = client.call_reset()
    assert response.success, response.message
    msg, point = last_trajectory_point(client)
    assert list(msg.joint_names) == list(JOINT_NAMES)
    np.testing.assert_array_equal(point.positions, initial)
    np.testing.assert_array_equal(point.velocities, np.zeros(6))
    duration = seconds(point.time_from_start)
    assert duration == pytest.approx(move_duration(initial - start, SPEED, ACCEL), abs=1e-9)
    client.spin_until(lambda: len(client.joints) > 0, "the reset's joint_states", 5.0)
    np.testing.assert_array_equal(joint_positions_from_msg(client.joints[-1]), initial)

    # A walk: every answer is what the core predicts (cut, clamped, or refused).
    expected = initial.copy()
    rng = np.random.default_rng(3)
    counts = {"answered": 0, "refused": 0, "limit": 0, "cut": 0}
    for k in range(14):
        increment = rng.uniform(-1.2, 1.2, 6) * MAX_STEP_RAD * 0.6
        if k == 0:
            increment = np.array([-0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # into the pan limit
        elif k == 1:
            increment = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.0])  # beyond max_step: cut
        plan = env.plan_step(expected, expected, increment)
        if plan.refused is not None:
            assert "workspace box" in plan.refused
            client.refused(increment, "workspace box")
            counts["refused"] += 1
            continue
        n_status = len(client.status)
        if k % 2:  # shuffled names: mapped by name, never by index
            order = rng.permutation(6)
            js, ps = client.step(increment[order], [JOINT_NAMES[i] for i in order])
        else:
            js, ps = client.step(increment)
        check_answer(js, ps, plan.target, atol=0.0)
        expected = plan.target
        counts["answered"] += 1
        if plan.limit_clamped or plan.step_clamped:
            status = new_status(client, n_status, client.last_sent_ns)
            assert "clamped" in status.message
            assert {kv.key: kv.value for kv in status.values}["moved"] == "true"
            counts["limit"] += plan.limit_clamped
            counts["cut"] += plan.step_clamped
    assert counts["answered"] >= 5 and counts["refused"] >= 1 and counts["limit"] >= 1, counts
    assert counts["cut"] >= 1, counts

    # Malformed commands and stale stamps: refused as by the sim, nothing moves.
    for kind in ("nan", "unknown name", "five joints", "stale stamp", "repeated stamp",
                 "empty position"):
        n_traj, last_accepted = len(client.fake.trajectories), client.last_sent_ns
        refuse(client, kind)
        client.last_sent_ns = last_accepted  # refused stamps are not "used"
        assert len(client.fake.trajectories) == n_traj
    js, ps = client.step(np.zeros(6))
    check_answer(js, ps, expected, atol=0.0)

    # One command at a time: a second one while the first moves is refused ("busy").
    n_status = len(client.status)
    first = client.send(np.array([0.4, 0, 0, 0, 0, 0]))
    second = client.send(np.zeros(6))
    status = new_status(client, n_status, second)
    assert "busy" in status.message
    found = client.answer(first)
    assert found is not None and client.answer(second, timeout=0.3) is None
    check_answer(*found, env.plan_step(expected, expected, np.array([0.4, 0, 0, 0, 0, 0])).target,
                 atol=0.0)


def test_program_not_running_and_speed_scaling(start_bridge) -> None:
    client = start_bridge()
    assert client.call_reset().success
    q = Q0.copy()

    # Program stopped: commands and resets are refused with the reason, nothing is sent.
    client.fake.set_program_running(False)
    client.spin_for(SETTLE_S)
    client.refused(np.full(6, 0.1), "robot_program_running is false")
    response = client.call_reset()
    assert not response.success and "robot_program_running is false" in response.message
    client.fake.set_program_running(True)
    client.spin_for(SETTLE_S)
    js, ps = client.step(np.full(6, 0.1))
    q = check_answer(js, ps, q + 0.1, atol=0.0)

    # Speed scaling 0 (slider at 0, paused, safeguard stop): refused instead of hanging.
    client.fake.set_speed_scaling(0.0)
    client.spin_for(SETTLE_S)
    client.refused(np.full(6, 0.1), "speed scaling is 0.0 %")

    # At 50 % the scaled controller takes twice as long; the bridge waits for it.
    client.fake.set_speed_scaling(50.0)
    client.spin_for(SETTLE_S)
    increment = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    duration = move_duration(increment, SPEED, ACCEL)
    t0 = time.monotonic()
    js, ps = client.step(increment)
    elapsed = time.monotonic() - t0
    q = check_answer(js, ps, q + increment, atol=0.0)  # exact: the arm was there, at rest
    _, point = last_trajectory_point(client)  # robot time: the controller stretches it
    assert seconds(point.time_from_start) == pytest.approx(duration, abs=1e-9)
    move = client.fake.moves[-1]
    assert move.reached is not None
    assert move.reached - move.received >= 2 * duration - 1e-9, (move, duration)
    assert elapsed >= 2 * duration - 1e-9, (elapsed, duration)  # sent before, answered after

    # The program stopping mid-move ends the step: measured state, a warning, no stop sent.
    client.fake.set_speed_scaling(10.0)
    client.spin_for(SETTLE_S)
    n_status, n_traj = len(client.status), len(client.fake.trajectories)
    stamp = client.send(-increment)
    # A fifth of the way (~0.5 s at 10 %; the fake cannot jump ahead), a moment for the
    # bridge to see it, then the program stops.
    client.spin_until(lambda: q[0] - client.fake.position[0] >= 0.1, "the arm on its way", 5.0)
    client.spin_for(0.1)
    client.fake.set_program_running(False)
    stopped_at = client.fake.position  # the robot stops where it is
    move = client.fake.moves[-1]
    assert len(client.fake.trajectories) == n_traj + 1 and move.reached is None, move
    found = client.answer(stamp)
    assert found is not None
    moved = joint_positions_from_msg(found[0])
    # A measured state on the way: past the start, no further than where the arm stopped,
    # which is short of the target.
    assert q[0] > moved[0] >= stopped_at[0] > move.goal[0], (moved, stopped_at, move.goal)
    np.testing.assert_array_equal(moved[1:], q[1:])
    status = new_status(client, n_status, stamp)
    values = {kv.key: kv.value for kv in status.values}
    assert "program stopped" in status.message and values["moved"] == "true"
    assert values["reached"] == "false"
    client.spin_for(SETTLE_S)
    assert len(client.fake.trajectories) == n_traj + 1, "a command was sent while stopped"


def test_watchdog_and_arrival_timeout_stop_the_arm(start_bridge) -> None:
    # The blocked move below times out after 0.1 + settle_s robot-s, well before the watchdog;
    # settle_s leaves the fake arm (in this process, which may stall) ample time to settle.
    watchdog_s, settle_s = 2.0, 1.0
    client = start_bridge("-p", f"watchdog_timeout_s:={watchdog_s}",
                          "-p", f"settle_timeout_s:={settle_s}")
    assert client.call_reset().success
    client.fake.set_speed_scaling(5.0)  # a 0.25 s move now takes 5 s: the watchdog is first
    client.spin_for(SETTLE_S)
    n_status, n_traj = len(client.status), len(client.fake.trajectories)
    increment = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    t0 = time.monotonic()
    stamp = client.send(increment)  # ... and then the agent says nothing more
    found = client.answer(stamp, timeout=ANSWER_TIMEOUT_S)
    elapsed = time.monotonic() - t0
    assert found is not None, "no answer after the watchdog"
    status = new_status(client, n_status, stamp)
    assert "watchdog" in status.message and "stopped" in status.message, status.message
    # Not before the agent was silent for watchdog_timeout_s, counted from the bridge's receipt
    # of the command (after t0); the silence the bridge reports fits inside what we saw.
    silent = float(re.search(r"no command for ([0-9.]+) s", status.message).group(1))
    assert watchdog_s <= silent <= elapsed + 0.005 and elapsed > watchdog_s, (silent, elapsed)
    # The stop: one more trajectory, holding the position the arm had when it fired.
    client.spin_until(lambda: len(client.fake.trajectories) >= n_traj + 2, "the stop", 5.0)
    assert len(client.fake.trajectories) == n_traj + 2
    _, hold = last_trajectory_point(client)
    answered = joint_positions_from_msg(found[0])
    np.testing.assert_allclose(hold.positions, answered, atol=1e-12)
    np.testing.assert_array_equal(hold.velocities, np.zeros(6))
    assert seconds(hold.time_from_start) == pytest.approx(UrBridgeConfig().stop_duration_s)
    move, stop = client.fake.moves[-2:]
    assert move.reached is None, "the move was over before the watchdog fired"
    assert stop.received - t0 > watchdog_s
    # Stopped short of +0.5: the arm had moved, and the hold is no further than where the stop
    # found it, short of the target.
    assert move.start[0] < answered[0] <= stop.start[0] < move.goal[0], (answered, stop.start)
    # The arm does not keep going: it comes to rest on the hold (at full speed, to be quick).
    client.fake.set_speed_scaling(100.0)
    here = wait_until_at_rest(client, "the arm to come to rest on the hold")
    np.testing.assert_allclose(here, answered, rtol=0, atol=1e-12)
    client.spin_for(SETTLE_S)  # the bridge sees 100 %
    assert len(client.fake.trajectories) == n_traj + 2

    # The next step starts from where the arm stopped, not from the abandoned target.
    js, ps = client.step(np.full(6, 0.05))
    here = check_answer(js, ps, here + 0.05, atol=0.0)

    # An arm that stops short (blocked, a payload): a timeout, reported, and a stop.
    client.fake.set_parameters([Parameter("tracking_offset", value=-0.01)])
    n_status, n_traj, n_moves = (len(client.status), len(client.fake.trajectories),
                                 len(client.fake.moves))
    duration = move_duration(np.full(6, 0.1), SPEED, ACCEL)
    t0 = time.monotonic()
    stamp = client.send(np.full(6, 0.1))
    found = client.answer(stamp, timeout=duration + settle_s + 4.0)
    elapsed = time.monotonic() - t0
    assert found is not None
    # Not before duration + settle_timeout_s of robot time (the bridge's clock may start a few
    # 10 ms control periods early); later under load.
    assert duration + settle_s - 0.05 <= elapsed, (elapsed, duration)
    move = client.fake.moves[n_moves]
    assert move.reached is not None  # the arm settled short of the target long before
    np.testing.assert_allclose(move.goal, here + 0.09, rtol=0, atol=1e-12)
    np.testing.assert_allclose(joint_positions_from_msg(found[0]), here + 0.09, atol=1e-9)
    status = new_status(client, n_status, stamp)
    assert "not within 0.002 rad of the target" in status.message, status.message
    assert {kv.key: kv.value for kv in status.values}["reached"] == "false"
    client.spin_until(lambda: len(client.fake.trajectories) >= n_traj + 2, "the stop", 5.0)
    assert len(client.fake.trajectories) == n_traj + 2  # the move and the stop
    assert client.fake.moves[-1].received - t0 >= duration + settle_s - 0.05


def test_dry_run_sends_nothing_and_answers_the_measured_state(start_bridge, node_processes
                                                              ) -> None:
    client = start_bridge("-p", "dry_run:=true", fake={"program_running": False})
    start = client.fake.position
    js, ps = client.step(np.full(6, 0.3))
    check_answer(js, ps, start, atol=0.0)  # the CURRENT measured state, not the target
    response = client.call_reset()
    assert response.success and "dry run" in response.message
    assert client.fake.trajectories == [] and client.fake.forward_commands == []
    np.testing.assert_array_equal(client.fake.position, start)
    _, err = node_processes.stop(client.proc)
    assert "dry run (step): would send JointTrajectory" in err, err
    assert "dry run (reset): would send JointTrajectory" in err, err


def test_forward_position_streams_bounded_setpoints(start_bridge) -> None:
    client = start_bridge("-p", "command_interface:=forward_position")
    start = client.fake.position
    assert client.call_reset().success
    commands = [np.array(c) for _, c in client.fake.forward_commands]
    assert len(commands) >= 10 and client.fake.trajectories == []
    np.testing.assert_allclose(commands[-1], Q0, atol=1e-12)
    lo, hi = np.minimum(start, Q0) - 1e-12, np.maximum(start, Q0) + 1e-12
    assert all(np.all((c >= lo) & (c <= hi)) for c in commands), "a setpoint left the path"
    jumps = np.max(np.abs(np.diff(np.array(commands), axis=0)))
    assert jumps <= 1.5 * SPEED * 0.05, jumps  # no jumps: a cubic streamed at ~100 Hz
    js, ps = client.step(np.full(6, 0.2))
    check_answer(js, ps, Q0 + 0.2, atol=UrBridgeConfig().goal_tolerance)  # "once there"
    client.spin_until(lambda: np.allclose(client.fake.position, Q0 + 0.2, rtol=0, atol=1e-12),
                      "the arm on the last setpoint", 5.0)
    client.spin_for(0.1)
    np.testing.assert_allclose(client.fake.position, Q0 + 0.2, atol=1e-12)  # rests on it


def test_refuses_to_start(ros_domain, node_processes) -> None:
    """Collision with the driver's topic, a robot that is not a UR arm, no driver, a bad
    parameter: each exits with code 2 naming the problem (processes run in parallel)."""
    context = Context()
    rclpy.init(context=context)
    fake = FakeUrDriver(namespace=DRIVER_NS, context=context,
                        joint_names=[f"joint_{i}" for i in range(1, 7)])
    executor = make_executor(fake, context=context)
    cases = {
        "resolves to '/joint_states'": ("--ros-args",),
        "remapped onto the driver's topic": ("--namespace", "/e", "--ros-args", "-r",
                                             "joint_states:=/joint_states"),
        "not a UR arm's six joints": ("--namespace", "/b", "--ros-args",
                                      "-p", f"driver_namespace:={DRIVER_NS}"),
        "no joint_states from the driver on /nobody/joint_states": (
            "--namespace", "/c", "--ros-args", "-p", "driver_namespace:=/nobody",
            "-p", "startup_timeout_s:=2.0"),
        "watchdog_timeout_s": ("--namespace", "/d", "--ros-args",
                               "-p", "watchdog_timeout_s:=0.1"),
    }
    try:
        procs = {what: node_processes.start(MODULE, *args) for what, args in cases.items()}
        done = spin_until(executor, lambda: all(p.poll() is not None for p in procs.values()),
                          40.0)
        assert done, [what for what, p in procs.items() if p.poll() is None]
        for what, proc in procs.items():
            _, err = proc.communicate(timeout=5)
            assert proc.returncode == 2, f"{what}: rc {proc.returncode}\n{err}"
            expect = "resolves to '/joint_states'" if what.startswith("remapped") else what
            assert expect in err, f"'{expect}' not on stderr:\n{err}"
    finally:
        executor.shutdown(timeout_sec=1.0)
        fake.destroy_node()
        rclpy.try_shutdown(context=context)
