"""The ROS-free contract server: what every arm node answers, checked without a ROS graph.

``ArmContractServer`` is driven directly with decoded command fields; a recording port stands in
for the node's publishers and a small backend for the arm (a kinematic arm that clamps onto the
joint limits by the server's own ``limit_target``, as the UR bridge's envelope does). Every
refusal must move nothing, answer nothing, report once (``moved=false``, the command's stamp)
and leave the next good command served.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import pytest

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_STEP_RAD,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    ContractError,
)
from pccl_sim_bridge.contract_server import (
    ACCEPTED,
    IDLE_AFTER_S,
    Answer,
    ArmContractServer,
    ArmReading,
    Command,
    ResetReply,
    ResetStart,
    StatusReport,
    StepVerdict,
    Verdict,
    cut_increment,
    limit_target,
    parse_increment,
    step_clamp_note,
)
from pccl_sim_bridge.kinematics import UR5eKinematics

KIN = UR5eKinematics()
LO, HI = POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1]
Q0 = np.array(PAPER_INITIAL_POSE)
NAMES = list(JOINT_NAMES)


@dataclass
class RecordingPort:
    """The node's publishers and reset service, recorded."""

    answers: list[Answer] = field(default_factory=list)
    reports: list[StatusReport] = field(default_factory=list)
    replies: list[ResetReply] = field(default_factory=list)

    def publish_answer(self, answer: Answer) -> None:
        self.answers.append(answer)

    def publish_report(self, report: StatusReport) -> None:
        self.reports.append(report)

    def respond_reset(self, reply: ResetReply) -> None:
        self.replies.append(reply)


class KinematicArm:
    """A backend that moves at once: the target clamped onto ``lower``/``upper``.

    ``refuse_with`` makes it refuse every command (busy, unsafe, ...); ``deferred`` makes it
    answer later (``pending`` holds the commands not answered yet), as the real arm does.
    """

    def __init__(self, lower: np.ndarray = LO, upper: np.ndarray = HI) -> None:
        self.lower, self.upper = np.asarray(lower), np.asarray(upper)
        self.position = Q0.copy()
        self.received = 0
        self.executed: list[Command] = []
        self.refuse_with: str | None = None
        self.deferred = False
        self.pending: list[Command] = []
        self.reset_start: ResetStart | None = None  # None: at the initial pose at once

    def command_received(self) -> None:
        self.received += 1

    def plan_step(self, command: Command) -> StepVerdict:
        return ACCEPTED if self.refuse_with is None else Verdict(refused=self.refuse_with)

    def execute_step(self, command: Command, verdict: StepVerdict) -> ArmReading | None:
        self.executed.append(command)
        self.position, _ = limit_target(self.position, command.increment, self.lower,
                                        self.upper)
        if self.deferred:
            self.pending.append(command)
            return None
        return self.reading()

    def begin_reset(self) -> ResetStart:
        if self.reset_start is not None:
            return self.reset_start
        self.position = Q0.copy()
        return ResetStart(reading=self.reading())

    def reading(self) -> ArmReading:
        return ArmReading(self.position.copy(), np.zeros(NUM_JOINTS), np.ones(NUM_JOINTS))


class Clock:
    """A settable clock: ``ns`` for the node's ROS clock, ``s`` for the monotonic one."""

    def __init__(self) -> None:
        self.ns = 5_000_000_000
        self.s = 100.0


@pytest.fixture
def arm() -> KinematicArm:
    return KinematicArm()


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def port() -> RecordingPort:
    return RecordingPort()


@pytest.fixture
def server(arm: KinematicArm, port: RecordingPort, clock: Clock) -> ArmContractServer:
    return ArmContractServer(arm, port, KIN, max_step=MAX_STEP_RAD, initial_pose=Q0,
                             clock_ns=lambda: clock.ns, monotonic=lambda: clock.s)


def values(report: StatusReport) -> dict[str, str]:
    return dict(report.values)


def assert_refused(server: ArmContractServer, arm: KinematicArm, port: RecordingPort,
                   stamp_ns: int, expect: str, before: tuple) -> None:
    """One report naming ``expect`` (moved=false, the stamp); nothing moved or answered."""
    n_answers, n_reports, n_executed, last, position = before
    assert len(port.answers) == n_answers, "a refused command was answered"
    assert len(arm.executed) == n_executed, "a refused command reached the arm"
    np.testing.assert_array_equal(arm.position, position)
    assert server.last_stamp_ns == last, "a refused stamp was used up"
    assert len(port.reports) == n_reports + 1
    report = port.reports[-1]
    assert report.text.startswith("command refused, arm not moved: ") and expect in report.text
    assert values(report) == {"stamp_ns": str(stamp_ns), "moved": "false"}
    assert report.values[-1] == ("moved", "false")


def snapshot(server: ArmContractServer, arm: KinematicArm, port: RecordingPort) -> tuple:
    return (len(port.answers), len(port.reports), len(arm.executed), server.last_stamp_ns,
            arm.position.copy())


def serve_good(server: ArmContractServer, port: RecordingPort, stamp_ns: int) -> Answer:
    """A valid zero command is accepted and answered under its own stamp."""
    assert server.handle_command(NAMES, np.zeros(NUM_JOINTS), stamp_ns)
    assert port.answers[-1].stamp_ns == stamp_ns
    return port.answers[-1]


BAD_COMMANDS = {
    "nan": (NAMES, [0.1, math.nan, 0, 0, 0, 0], "non-finite values"),
    "inf": (NAMES, [0, 0, -math.inf, 0, 0, 0], "non-finite values"),
    "five joints": (NAMES[:5], [0.1] * 5, "missing joints ['wrist_3_joint']"),
    "six names, five values": (NAMES, [0.1] * 5, "6 names but 5 values"),
    "seven values": ([*NAMES, "gripper_joint"], [0.1] * 7, "unknown joint names"),
    "unknown name": ([*NAMES[:5], "gripper_joint"], [0.1] * 6,
                     "unknown joint names ['gripper_joint']"),
    "duplicate name": ([*NAMES[:5], NAMES[0]], [0.1] * 6,
                       "duplicate joint names ['shoulder_pan_joint']"),
    "empty position": (NAMES, [], "'position' is empty"),
}


@pytest.mark.parametrize("kind", sorted(BAD_COMMANDS))
def test_a_malformed_command_is_refused_without_moving(server, arm, port, kind) -> None:
    serve_good(server, port, 10)
    names, position, expect = BAD_COMMANDS[kind]
    before = snapshot(server, arm, port)
    received = arm.received
    assert not server.handle_command(names, np.array(position, dtype=np.float64), 11)
    assert_refused(server, arm, port, 11, expect, before)
    assert arm.received == received + 1  # even a malformed command feeds the watchdog
    assert "pccl/joint_increment" in port.reports[-1].text
    serve_good(server, port, 11)  # the refused stamp was not used up: 11 is still fresh


@pytest.mark.parametrize("offset", [0, -1, -10**9])
def test_a_stale_or_repeated_stamp_is_refused(server, arm, port, offset) -> None:
    serve_good(server, port, 2_000)
    before = snapshot(server, arm, port)
    stamp_ns = 2_000 + offset
    assert not server.handle_command(NAMES, np.full(NUM_JOINTS, 0.1), stamp_ns)
    assert_refused(server, arm, port, stamp_ns, "stale or repeated stamp", before)
    assert "last accepted 2000 ns" in port.reports[-1].text
    serve_good(server, port, 2_001)


def test_the_first_command_may_carry_stamp_zero(server, port) -> None:
    serve_good(server, port, 0)


def test_an_unreadable_command_is_reported_with_stamp_minus_one(server, arm, port) -> None:
    server.refuse_unreadable("not a sensor_msgs/JointState")
    assert arm.received == 1 and port.answers == [] and arm.executed == []
    assert values(port.reports[-1]) == {"stamp_ns": "-1", "moved": "false"}
    assert "not a sensor_msgs/JointState" in port.reports[-1].text


def test_the_rules_match_the_typed_path_of_the_contract_package() -> None:
    """``parse_increment`` words every refusal as ``conversions`` does for typed messages."""
    from pccl_msgs_py.conversions import command_increment_from_fields

    cases = [(names, position, 5) for names, position, _ in BAD_COMMANDS.values()]
    cases += [(NAMES, [0.1] * 6, 3), (NAMES, [0.1] * 6, 4)]  # stale, repeated (last 4)
    for names, position, stamp_ns in cases:
        with pytest.raises(ContractError) as ours:
            parse_increment(names, position, stamp_ns, 4)
        with pytest.raises(ContractError) as theirs:
            command_increment_from_fields(names, position, stamp_ns, 4)
        assert str(ours.value) == str(theirs.value)
    shuffled = NAMES[::-1]
    np.testing.assert_array_equal(parse_increment(shuffled, np.arange(6.0), 5, 4),
                                  command_increment_from_fields(shuffled, np.arange(6.0), 5, 4))


def test_names_are_mapped_by_name_not_by_index(server, arm, port) -> None:
    rng = np.random.default_rng(0)
    order = rng.permutation(NUM_JOINTS)
    increment = np.array([0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert server.handle_command([NAMES[i] for i in order], increment[order], 1)
    np.testing.assert_array_equal(arm.executed[-1].increment, increment)
    np.testing.assert_array_equal(port.answers[-1].position, Q0 + increment)


def test_increments_beyond_the_per_step_maximum_are_cut_and_reported(server, arm, port
                                                                     ) -> None:
    requested = np.array([2.0, -2.0, 1.0, -0.1, 0.0, 1.7e308])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a huge (finite) value must not overflow the note
        assert server.handle_command(NAMES, requested, 7)
    command = arm.executed[-1]
    np.testing.assert_array_equal(command.requested, requested)
    np.testing.assert_array_equal(
        command.increment, [MAX_STEP_RAD, -MAX_STEP_RAD, MAX_STEP_RAD, -0.1, 0.0, MAX_STEP_RAD])
    assert command.step_clamped
    assert np.max(np.abs(port.answers[-1].position - Q0)) <= MAX_STEP_RAD
    report = port.reports[-1]
    assert "exceeds the per-step maximum 0.5236 rad: clamped" in report.text
    assert "1.7e+308" in report.text
    assert values(report) == {"stamp_ns": "7", "moved": "true"}
    # The report comes before the answer, and an increment within the maximum reports nothing.
    n_reports = len(port.reports)
    assert server.handle_command(NAMES, np.full(NUM_JOINTS, MAX_STEP_RAD), 8)
    assert len(port.reports) == n_reports and not arm.executed[-1].step_clamped


def test_a_smaller_per_step_maximum_is_the_one_applied(arm, port, clock) -> None:
    server = ArmContractServer(arm, port, KIN, max_step=0.1, initial_pose=Q0,
                               clock_ns=lambda: clock.ns)
    assert server.handle_command(NAMES, np.full(NUM_JOINTS, 0.3), 1)
    np.testing.assert_allclose(port.answers[-1].position, Q0 + 0.1, rtol=0, atol=1e-15)
    assert "maximum 0.1000 rad" in port.reports[-1].text


def test_joint_limits_are_never_exceeded(server, arm, port) -> None:
    """A random walk with oversized increments: every answer inside the limits, one step each."""
    rng = np.random.default_rng(1)
    previous, at_a_limit = Q0.copy(), 0
    for k in range(600):
        increment = rng.uniform(-3.0, 3.0, NUM_JOINTS) * (1.0 + 0.5 * np.sin(k))
        assert server.handle_command(NAMES, increment, k + 1)
        q = port.answers[-1].position
        assert np.all(q >= LO) and np.all(q <= HI), q
        assert np.max(np.abs(q - previous)) <= MAX_STEP_RAD + 1e-12
        at_a_limit += int(np.any((q == LO) | (q == HI)))
        previous = q
    assert at_a_limit > 50, "the walk never pressed against a limit"


def test_a_joint_outside_the_limits_comes_back_but_never_goes_further_out() -> None:
    lower, upper = np.full(NUM_JOINTS, -1.0), np.full(NUM_JOINTS, 1.0)
    base = np.array([-1.5, 0.0, 0.9, 1.2, 0.0, 0.0])
    cut = np.array([-0.3, 0.0, 0.5, 0.1, 0.0, 0.0])
    target, outside = limit_target(base, cut, lower, upper)
    assert outside
    np.testing.assert_array_equal(target, [-1.5, 0.0, 1.0, 1.2, 0.0, 0.0])
    back, _ = limit_target(base, -cut, lower, upper)
    assert back[0] == pytest.approx(-1.2) and back[3] == pytest.approx(1.1)
    assert np.all(np.abs(target - base) <= np.abs(cut))
    inside, outside = limit_target(np.zeros(NUM_JOINTS), np.full(NUM_JOINTS, 0.5), lower, upper)
    assert not outside
    np.testing.assert_array_equal(inside, np.full(NUM_JOINTS, 0.5))


def test_the_answer_carries_the_command_stamp_and_the_fk_pose(server, arm, port, clock
                                                              ) -> None:
    clock.ns = 1  # the node's clock far behind the agent's: the answer still has its stamp
    stamps = [1_700_000_000_123_456_789, 1_700_000_000_123_456_790, 1_800_000_000_000_000_000]
    for stamp_ns in stamps:
        assert server.handle_command(NAMES, np.full(NUM_JOINTS, 0.05), stamp_ns)
        answer = port.answers[-1]
        assert answer.stamp_ns == stamp_ns
        np.testing.assert_array_equal(answer.position, arm.position)
        np.testing.assert_array_equal(answer.velocity, np.zeros(NUM_JOINTS))
        np.testing.assert_array_equal(answer.effort, np.ones(NUM_JOINTS))
        fk = KIN.fk(arm.position)
        np.testing.assert_array_equal(answer.ee_position, fk.position)
        np.testing.assert_array_equal(answer.ee_quat_xyzw, fk.quat_xyzw)
    assert len(port.answers) == len(stamps)  # exactly one answer per command
    assert server.last_stamp_ns == stamps[-1]
    assert server.last_published_ns == stamps[-1]


def test_a_backend_refusal_moves_nothing_and_keeps_the_stamp_fresh(server, arm, port) -> None:
    serve_good(server, port, 1)
    arm.refuse_with = "busy: the step with stamp 1 ns is still executing"
    before = snapshot(server, arm, port)
    assert not server.handle_command(NAMES, np.full(NUM_JOINTS, 2.0), 2)  # cut, then refused
    assert_refused(server, arm, port, 2, "busy", before)  # the cut's note is not reported
    arm.refuse_with = None
    serve_good(server, port, 2)


def test_a_deferred_answer_keeps_the_stamp_and_reports_a_missed_target(server, arm, port
                                                                       ) -> None:
    arm.deferred = True
    assert server.handle_command(NAMES, np.full(NUM_JOINTS, 0.1), 42)
    assert port.answers == [] and server.last_stamp_ns == 42
    command = arm.pending.pop()
    server.answer_step(command.stamp_ns, arm.reading(), reached=False, reason="watchdog")
    report = port.reports[-1]
    assert report.text == ("target not reached: watchdog; answered with the measured state")
    assert report.values == (("stamp_ns", "42"), ("reached", "false"), ("moved", "true"))
    assert port.answers[-1].stamp_ns == 42
    server.answer_step(43, arm.reading())  # reached: an answer and no report
    assert len(port.reports) == 1 and port.answers[-1].stamp_ns == 43


def test_reset_at_once_is_stamped_above_everything_published(server, arm, port, clock
                                                             ) -> None:
    clock.ns = 10  # the node's clock behind the agent's stamps
    assert server.handle_command(NAMES, np.full(NUM_JOINTS, 0.1), 1_000)
    reply = server.handle_reset()
    assert reply == ResetReply(True, f"at initial pose {Q0.tolist()}")
    answer = port.answers[-1]
    assert answer.stamp_ns == 1_001
    np.testing.assert_array_equal(answer.position, Q0)
    assert server.handle_reset().success and port.answers[-1].stamp_ns == 1_002
    clock.ns = 5_000  # ahead again: the clock wins
    server.handle_reset()
    assert port.answers[-1].stamp_ns == 5_000
    assert server.own_stamp() == 5_001  # never the same stamp twice
    assert server.last_stamp_ns == 1_000  # resets do not touch the command stamps
    serve_good(server, port, 1_001)


def test_reset_refused_under_way_and_failed(server, arm, port) -> None:
    arm.reset_start = ResetStart(refused="robot_program_running is false")
    reply = server.handle_reset()
    assert reply == ResetReply(False, "reset refused, arm not moved: robot_program_running is "
                                      "false")
    assert port.answers == []
    assert port.reports[-1].values == (("request", "reset"), ("moved", "false"))
    assert port.reports[-1].text == reply.message

    arm.reset_start = ResetStart()  # under way: the reply follows on arrival
    assert server.handle_reset() is None and port.replies == []
    done = server.finish_reset(True, arm.reading())
    assert port.replies == [done] and done.success and "at initial pose" in done.message
    assert len(port.answers) == 1

    assert server.handle_reset() is None
    failed = server.finish_reset(False, arm.reading(), "the reset took longer than 60 s")
    assert failed == ResetReply(False, "reset failed: the reset took longer than 60 s")
    assert port.replies[-1] == failed
    assert port.reports[-1].values == (("request", "reset"), ("reached", "false"),
                                       ("moved", "true"))
    assert len(port.answers) == 2  # the measured state is published either way
    assert port.answers[1].stamp_ns > port.answers[0].stamp_ns

    arm.reset_start = ResetStart(reading=arm.reading(), message="dry run: not moved")
    assert server.handle_reset() == ResetReply(True, "dry run: not moved")


def test_idle_is_due_only_after_a_silence(server, port, clock) -> None:
    assert server.idle_due()  # never heard from the agent
    serve_good(server, port, 1)
    assert not server.idle_due()
    clock.s += IDLE_AFTER_S - 1e-3
    assert not server.idle_due()
    assert server.idle_due(clock.s + 2e-3)
    serve_good(server, port, 2)
    assert not server.idle_due(clock.s)


def test_cut_increment_and_its_note() -> None:
    cut, clamped = cut_increment(np.array([0.1, -0.7, 0.7, 0.0, 0.5, -0.5]), 0.5)
    assert clamped
    np.testing.assert_array_equal(cut, [0.1, -0.5, 0.5, 0.0, 0.5, -0.5])
    same, clamped = cut_increment(cut, 0.5)
    assert not clamped and np.array_equal(same, cut)
    note = step_clamp_note(np.array([0.1234567891, 1.0, 0, 0, 0, 0]), 0.5)
    assert note == ("increment [0.123457, 1.0, 0.0, 0.0, 0.0, 0.0] exceeds the per-step maximum "
                    "0.5000 rad: clamped")
