"""The arm side of the lockstep contract, free of ROS: one answer path for every arm node.

``sim_node`` (MuJoCo) and ``ur_bridge_node`` (a real UR5e behind the UR driver) answer the same
contract, so what a command means lives here once, as plain Python that unit tests drive
without a ROS graph:

- a ``pccl/joint_increment`` command is validated (six joints mapped by name, no NaN/inf, a
  non-empty ``position``, a stamp newer than the last accepted one), cut to the per-step
  maximum (``cut_increment``, reported with ``step_clamp_note``), then handed to the arm's
  backend, which may refuse it (busy, unsafe, ...) or accept it;
- an accepted command is answered with ``joint_states`` + ``pccl/ee_pose`` (the FK of the
  reported joints) carrying the command's stamp; a refused one moves nothing, gets no answer
  and is reported once (``moved=false``, the command's ``stamp_ns``);
- ``pccl/reset`` is answered once the arm is at the initial pose, with a state stamped by the
  node itself, above every stamp it published before (``own_stamp``);
- with no command for ``IDLE_AFTER_S`` a node may publish its state unasked (``idle_due``).

The arm-specific part is an ``ArmBackend`` (step the simulator; or send a trajectory and wait
for the driver's joint state); the ROS part is a ``ContractPort`` (publishers, the reset
service), implemented once by ``contract_server_node.ContractNodeMixin``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from pccl_msgs_py.contract import ContractError, order_by_name

IDLE_AFTER_S = 0.5
"""With no command for this long, a node publishes its state at its idle rate."""
COMMAND_WHAT = "pccl/joint_increment"
"""How error texts name the command topic."""


# --- what flows through the server --------------------------------------------------------
class Reading(Protocol):
    """A joint state the arm reports (JOINT_NAMES order); velocity/effort None when unknown."""

    @property
    def position(self) -> np.ndarray: ...

    @property
    def velocity(self) -> np.ndarray | None: ...

    @property
    def effort(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class ArmReading:
    """A plain ``Reading``, for backends that have no state object of their own."""

    position: np.ndarray
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None


class Command(NamedTuple):
    """A valid, fresh command: what a backend is asked to apply (a tuple: built every step)."""

    stamp_ns: int
    increment: np.ndarray  # (6,) rad, JOINT_NAMES order, cut to the per-step maximum
    requested: np.ndarray  # (6,) rad, JOINT_NAMES order, as sent
    step_clamped: bool  # some |requested| exceeded the per-step maximum


class StepVerdict(Protocol):
    """A backend's decision on a command: refused with a reason, or accepted with notes."""

    @property
    def refused(self) -> str | None: ...

    @property
    def notes(self) -> tuple[str, ...]: ...


@dataclass(frozen=True)
class Verdict:
    """A plain ``StepVerdict``."""

    refused: str | None = None
    notes: tuple[str, ...] = ()


ACCEPTED = Verdict()
"""A command the backend takes as it is."""


@dataclass(frozen=True)
class ResetStart:
    """How a backend begins a reset: refused, already there (``reading``), or under way.

    Under way (neither set): the backend calls ``ArmContractServer.finish_reset`` later.
    """

    refused: str | None = None
    reading: Reading | None = None
    message: str | None = None  # replaces "at initial pose ..." for an answer given at once


@dataclass(frozen=True)
class ResetReply:
    """The ``pccl/reset`` (std_srvs/Trigger) response."""

    success: bool
    message: str


class Answer(NamedTuple):
    """The values of one ``joint_states`` + ``pccl/ee_pose`` pair (one stamp for both)."""

    stamp_ns: int
    position: np.ndarray  # (6,) rad
    velocity: np.ndarray | None
    effort: np.ndarray | None
    ee_position: np.ndarray  # (3,) m, tool0 in base_link
    ee_quat_xyzw: np.ndarray  # (4,)


@dataclass(frozen=True)
class StatusReport:
    """One warning for the log and ``pccl/arm_status`` (DiagnosticStatus WARN)."""

    text: str
    values: tuple[tuple[str, str], ...]  # key/value pairs in order, "moved" last

    def value(self, key: str) -> str | None:
        """The value under ``key``, or None."""
        return dict(self.values).get(key)


class ArmBackend(Protocol):
    """The arm-specific half of an arm node."""

    def command_received(self) -> None:
        """Any command arrived (even a malformed one): the agent is alive."""
        ...

    def plan_step(self, command: Command) -> StepVerdict:
        """Refuse ``command`` with a reason, or accept it (nothing has moved yet)."""
        ...

    def execute_step(self, command: Command, verdict: StepVerdict) -> Reading | None:
        """Apply an accepted command; the state that answers it, or None when the backend
        answers later (or already did) through ``ArmContractServer.answer_step``."""
        ...

    def begin_reset(self) -> ResetStart:
        """Start the move to the initial pose."""
        ...


class ContractPort(Protocol):
    """Where the server's output goes: the node's publishers and its reset service."""

    def publish_answer(self, answer: Answer) -> None:
        """Publish ``joint_states`` and ``pccl/ee_pose``."""
        ...

    def publish_report(self, report: StatusReport) -> None:
        """Log a warning and publish it on ``pccl/arm_status``."""
        ...

    def respond_reset(self, reply: ResetReply) -> None:
        """Answer every ``pccl/reset`` request still waiting."""
        ...


class ForwardKinematics(Protocol):
    """``UR5eKinematics``: ``fk(q)`` with ``.position`` (3,) and ``.quat_xyzw`` (4,)."""

    def fk(self, q: np.ndarray): ...


# --- the rules, as functions ----------------------------------------------------------------
def parse_increment(names: Sequence[str], position: Sequence[float] | np.ndarray,
                    stamp_ns: int, last_stamp_ns: int) -> np.ndarray:
    """The increment (6,) of a command an arm may apply, so nothing malformed or stale moves.

    Raises ContractError on an empty ``position``, wrong, missing, unknown or duplicate names,
    a count mismatch, NaN/inf, or a stamp not newer than ``last_stamp_ns`` (lockstep).
    """
    if len(position) == 0:
        raise ContractError(f"{COMMAND_WHAT}: 'position' is empty (increments go there)")
    increment = order_by_name(names, position, COMMAND_WHAT)
    if stamp_ns <= last_stamp_ns:
        raise ContractError(f"stale or repeated stamp {stamp_ns} ns (last accepted "
                            f"{last_stamp_ns} ns): every command needs a newer stamp")
    return increment


def cut_increment(increment: np.ndarray, max_step: float) -> tuple[np.ndarray, bool]:
    """``increment`` (finite) cut to +-``max_step`` per joint, so no step moves further than
    the paper's action scale; and whether anything was cut."""
    if max(map(abs, increment.tolist())) <= max_step:  # the usual case, ~1 us for six floats
        return increment, False
    return np.minimum(np.maximum(increment, -max_step), max_step), True


def step_clamp_note(increment: np.ndarray, max_step: float) -> str:
    """The report of a cut increment, so the agent sees what it asked for and the limit."""
    shown = [round(float(v), 6) for v in increment]  # Python's round: no overflow at 1e308
    return f"increment {shown} exceeds the per-step maximum {max_step:.4f} rad: clamped"


def limit_target(base: np.ndarray, cut: np.ndarray, lower: np.ndarray, upper: np.ndarray
                 ) -> tuple[np.ndarray, bool]:
    """Target ``base + cut`` clamped onto the joint limits, so a command never leaves them.

    A joint already outside the limits (a real arm may start there) may move back towards
    them but never further out: the limits are widened to include ``base``, so
    ``|target - base| <= |cut|`` always. Returns (target, whether the raw target was outside).
    """
    raw = base + cut
    outside = bool(np.any((raw < lower) | (raw > upper)))
    return np.clip(raw, np.minimum(lower, base), np.maximum(upper, base)), outside


# --- the server -----------------------------------------------------------------------------
class ArmContractServer:
    """Answers the contract for one arm, so the sim and the real arm cannot drift apart.

    Args:
        backend: the arm-specific half (refuses or applies commands, runs resets).
        port: where answers, reports and reset replies go (the node's publishers).
        kinematics: FK of tool0 for ``pccl/ee_pose``.
        max_step: largest joint change per step (rad); bigger increments are cut to it.
        initial_pose: the joint angles a reset moves to (for the reset's message).
        clock_ns: the node's clock (ns), for the stamps of states it publishes unasked.
        monotonic: a monotonic clock (s), for the idle timing.
        last_command_time: when the agent was last heard of (monotonic s); -inf = never.
    """

    def __init__(self, backend: ArmBackend, port: ContractPort, kinematics: ForwardKinematics,
                 *, max_step: float, initial_pose: Sequence[float],
                 clock_ns: Callable[[], int], monotonic: Callable[[], float] = time.monotonic,
                 last_command_time: float = -math.inf) -> None:
        self.backend = backend
        self.port = port
        self.kinematics = kinematics
        self.max_step = float(max_step)
        self.initial_pose = tuple(float(v) for v in initial_pose)
        self._clock_ns = clock_ns
        self._monotonic = monotonic
        self.last_stamp_ns = -1  # newest accepted command
        self.last_published_ns = -1  # newest stamp on joint_states / pccl/ee_pose
        self.last_command_time = last_command_time

    # -- commands ----------------------------------------------------------------------------
    def validate(self, names: Sequence[str], position: Sequence[float] | np.ndarray,
                 stamp_ns: int) -> Command:
        """The command as a backend sees it, so every arm refuses the same inputs.

        Raises ContractError (see ``parse_increment``).
        """
        requested = parse_increment(names, position, stamp_ns, self.last_stamp_ns)
        increment, step_clamped = cut_increment(requested, self.max_step)
        return Command(stamp_ns, increment, requested, step_clamped)

    def handle_command(self, names: Sequence[str], position: Sequence[float] | np.ndarray,
                       stamp_ns: int) -> bool:
        """Serve one decoded command end to end, so a node only decodes and forwards.

        Returns True when the command was accepted (answered now or by the backend later).
        """
        self.backend.command_received()
        try:
            command = self.validate(names, position, stamp_ns)
        except ContractError as exc:
            self.refuse(stamp_ns, str(exc))
            return False
        verdict = self.backend.plan_step(command)
        if verdict.refused is not None:
            self.refuse(stamp_ns, verdict.refused)
            return False
        self.last_stamp_ns = stamp_ns
        self.last_command_time = self._monotonic()
        notes = verdict.notes
        if command.step_clamped:
            notes = (step_clamp_note(command.requested, self.max_step), *notes)
        if notes:
            self.warn(stamp_ns, "; ".join(notes), moved=True)
        reading = self.backend.execute_step(command, verdict)
        if reading is not None:
            self.publish_state(stamp_ns, reading)
        return True

    def refuse_unreadable(self, reason: str) -> None:
        """Report a command that could not even be decoded (its stamp unknown: -1)."""
        self.backend.command_received()
        self.refuse(-1, reason)

    def answer_step(self, stamp_ns: int, reading: Reading, reached: bool = True,
                    reason: str = "") -> None:
        """Answer an accepted command later, so a move that ends short still gets an answer.

        Not ``reached``: a warning first (``moved=true``, ``reached=false``) with ``reason``.
        """
        if not reached:
            self.warn(stamp_ns, f"target not reached: {reason}; answered with the measured "
                      "state", moved=True, reached=False)
        self.publish_state(stamp_ns, reading)

    # -- reset -------------------------------------------------------------------------------
    def at_initial_pose(self) -> str:
        """The message of a successful reset."""
        return f"at initial pose {list(self.initial_pose)}"

    def handle_reset(self) -> ResetReply | None:
        """Serve a ``pccl/reset`` request; None when the reply follows from ``finish_reset``."""
        start = self.backend.begin_reset()
        if start.refused is not None:
            text = f"reset refused, arm not moved: {start.refused}"
            self.report(text, moved=False, extra=(("request", "reset"),))
            return ResetReply(False, text)
        if start.reading is None:
            return None
        self.publish_state(self.own_stamp(), start.reading)
        return ResetReply(True, start.message or self.at_initial_pose())

    def finish_reset(self, reached: bool, reading: Reading, reason: str = "") -> ResetReply:
        """End a reset that was under way: publish the state, answer every waiting request."""
        if reached:
            self.publish_state(self.own_stamp(), reading)
            reply = ResetReply(True, self.at_initial_pose())
        else:
            text = f"reset failed: {reason}"
            self.report(text, moved=True, extra=(("request", "reset"), ("reached", "false")))
            self.publish_state(self.own_stamp(), reading)
            reply = ResetReply(False, text)
        self.port.respond_reset(reply)
        return reply

    # -- answers -----------------------------------------------------------------------------
    def own_stamp(self) -> int:
        """A stamp (ns) for a state published unasked (reset, idle), above every stamp
        published before whatever the agent's clock, so "newer than the last one I saw"
        tells a client the state is fresh."""
        return max(self._clock_ns(), self.last_published_ns + 1)

    def idle_due(self, now: float | None = None) -> bool:
        """True once the agent has been silent for ``IDLE_AFTER_S`` (monotonic ``now``)."""
        now = self._monotonic() if now is None else now
        return now - self.last_command_time >= IDLE_AFTER_S

    def publish_state(self, stamp_ns: int, reading: Reading) -> Answer:
        """Publish ``reading`` and its FK pose under ``stamp_ns``; the answer sent."""
        self.last_published_ns = max(self.last_published_ns, stamp_ns)
        pose = self.kinematics.fk(reading.position)
        answer = Answer(stamp_ns, reading.position, reading.velocity, reading.effort,
                        pose.position, pose.quat_xyzw)
        self.port.publish_answer(answer)
        return answer

    def refuse(self, stamp_ns: int, reason: str) -> None:
        """Report a refused command: nothing moved, no answer follows."""
        self.warn(stamp_ns, f"command refused, arm not moved: {reason}", moved=False)

    def warn(self, stamp_ns: int, text: str, moved: bool, reached: bool | None = None) -> None:
        """Report something about the command stamped ``stamp_ns``."""
        extra: tuple[tuple[str, str], ...] = (("stamp_ns", str(stamp_ns)),)
        if reached is not None:
            extra += (("reached", "true" if reached else "false"),)
        self.report(text, moved, extra)

    def report(self, text: str, moved: bool, extra: tuple[tuple[str, str], ...] = ()) -> None:
        """Send one ``StatusReport``: ``extra`` key/values, then ``moved``."""
        values = (*extra, ("moved", "true" if moved else "false"))
        self.port.publish_report(StatusReport(text, values))
