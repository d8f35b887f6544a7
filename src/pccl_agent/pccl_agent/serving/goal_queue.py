"""What ``serve`` does with the goals other systems send, ROS-free: validate, queue or pre-empt,
reach one at a time, and say how each ended.

The ROS side (``apps.serve``) only turns messages into ``offer`` calls and ``ReachReport``s
into ``pccl/reach_result`` messages, so the policy is unit-testable without a graph.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from pccl_msgs_py.arm import ArmTimeoutError
from pccl_msgs_py.contract import ContractError

if TYPE_CHECKING:  # torch and pinocchio stay unloaded until a server is built
    from pccl_agent.serving.reacher import Reacher
    from pccl_agent.task.validation import GoalValidator

GOAL_POLICIES = ("queue", "preempt")
REACHED, BUDGET_EXHAUSTED, PREEMPTED = "reached", "budget_exhausted", "preempted"
REJECTED, ARM_ERROR = "rejected", "arm_error"
OUTCOMES = (REACHED, BUDGET_EXHAUSTED, PREEMPTED, REJECTED, ARM_ERROR)


class Logger(Protocol):
    """The three severities the queue logs at (rclpy's node logger has them)."""

    def info(self, message: str) -> object: ...
    def warning(self, message: str) -> object: ...
    def error(self, message: str) -> object: ...


@dataclass
class ServeSettings:
    """How goals are served; one field per command-line flag."""

    epsilon: float
    max_steps: int
    goal_policy: str = "queue"
    queue_size: int = 16
    reset_each_goal: bool = False


@dataclass
class QueuedGoal:
    """An accepted goal: its stamp (its name in results), frame and validated pose."""

    stamp_ns: int
    frame_id: str
    pose7: np.ndarray  # (7,) position + unit quaternion xyzw


@dataclass
class ReachReport:
    """How one goal ended; ``values()`` are the result message's key-value pairs."""

    goal_stamp_ns: int
    frame_id: str
    outcome: str  # one of OUTCOMES
    message: str
    epsilon: float
    max_steps: int
    success: bool = False
    steps: int = 0
    position_error: float = math.nan
    orientation_error: float = math.nan
    final_stamp_ns: int | None = None
    final_joints: np.ndarray | None = field(default=None, repr=False)
    start_joints: np.ndarray | None = field(default=None, repr=False)

    @property
    def severity(self) -> str:
        """'OK' reached, 'ERROR' rejected or arm failure, 'WARN' otherwise."""
        if self.outcome == REACHED:
            return "OK"
        return "ERROR" if self.outcome in (REJECTED, ARM_ERROR) else "WARN"

    def values(self) -> dict[str, str]:
        """The result's values as strings (floats as Python reprs, 'nan' if not measured)."""
        return {
            "goal_stamp_ns": str(self.goal_stamp_ns),
            "success": "true" if self.success else "false",
            "steps": str(int(self.steps)),
            "position_error_m": repr(float(self.position_error)),
            "orientation_error_rad": repr(float(self.orientation_error)),
            "epsilon": repr(float(self.epsilon)),
            "outcome": self.outcome,
            "max_steps": str(int(self.max_steps)),
            "goal_frame_id": self.frame_id,
            "final_stamp_ns": "" if self.final_stamp_ns is None else str(self.final_stamp_ns),
            "final_joint_positions": _joints_text(self.final_joints),
            "start_joint_positions": _joints_text(self.start_joints),
        }


def _joints_text(joints: np.ndarray | None) -> str:
    return "" if joints is None else ",".join(repr(float(v)) for v in joints)


class GoalQueue:
    """Goals in, one reach at a time, one report per goal received.

    ``offer`` may be called while ``run_next`` is reaching (serve's executor fires goal
    callbacks while the arm is stepped), so a goal can queue or pre-empt mid-reach.
    """

    def __init__(self, reacher: Reacher, validator: GoalValidator, settings: ServeSettings,
                 publish: Callable[[ReachReport], None], log: Logger) -> None:
        if settings.goal_policy not in GOAL_POLICIES:
            raise ValueError(f"goal_policy must be one of {GOAL_POLICIES}, "
                             f"got '{settings.goal_policy}'")
        self.reacher = reacher
        self.validator = validator
        self.settings = settings
        self._publish = publish
        self._log = log
        self._pending: collections.deque[QueuedGoal] = collections.deque()
        self._running: QueuedGoal | None = None
        self._preempt = False

    def _report(self, goal_stamp_ns: int, frame_id: str, outcome: str, message: str,
                **measured: object) -> None:
        self._publish(ReachReport(goal_stamp_ns, frame_id, outcome, message,
                                  self.settings.epsilon, self.settings.max_steps, **measured))

    # -- goals in ------------------------------------------------------------------------
    def offer(self, stamp_ns: int, frame: str, position: list[float],
              quat_xyzw: list[float]) -> None:
        """Validate a goal, then queue it or let it pre-empt, per the goal policy."""
        check = self.validator.check(frame, position, quat_xyzw)
        if not check.ok:
            self._reject(stamp_ns, frame, f"goal rejected, arm not moved: {check.reason}")
            return
        goal = QueuedGoal(stamp_ns, frame, check.pose7)
        if self.settings.goal_policy == "preempt":
            while self._pending:
                old = self._pending.popleft()
                self._report(old.stamp_ns, old.frame_id, PREEMPTED,
                             f"pre-empted by goal {stamp_ns} before it started")
            self._pending.append(goal)
            if self._running is not None:
                self._preempt = True
        elif len(self._pending) >= self.settings.queue_size:
            self._reject(stamp_ns, frame, f"goal rejected, not attempted: queue full "
                                          f"({self.settings.queue_size} goals waiting)")
        else:
            self._pending.append(goal)

    def _reject(self, stamp_ns: int, frame: str, message: str) -> None:
        self._log.warning(f"goal {stamp_ns}: {message}")
        self._report(stamp_ns, frame, REJECTED, message)

    def abandon_pending(self, reason: str) -> None:
        """Answer every waiting goal with an ERROR result (the server cannot reach them)."""
        while self._pending:
            goal = self._pending.popleft()
            self._report(goal.stamp_ns, goal.frame_id, ARM_ERROR,
                         f"goal not attempted: {reason}")

    # -- reaching ------------------------------------------------------------------------
    def has_pending(self) -> bool:
        return bool(self._pending)

    def run_next(self, shutting_down: Callable[[], bool] = lambda: False) -> None:
        """Reach the oldest waiting goal (if any) and report it.

        An arm failure is reported as ``arm_error`` and serving goes on, unless
        ``shutting_down()`` says the failure is the process being stopped: then it re-raises.
        """
        if not self._pending:
            return
        goal = self._running = self._pending.popleft()
        self._preempt = False
        s = self.settings
        try:
            out = self.reacher.reach(goal.pose7, s.epsilon, s.max_steps,
                                     should_stop=lambda: self._preempt)
        except (ArmTimeoutError, ContractError, RuntimeError) as exc:
            if shutting_down():
                raise  # shut down (SIGINT/SIGTERM) while a step was in flight
            self._log.error(f"goal {goal.stamp_ns}: arm failed: {exc}")
            self._report(goal.stamp_ns, goal.frame_id, ARM_ERROR,
                         f"arm failed during the reach: {exc}")
            return
        finally:
            self._running = None
        if out.outcome == REACHED:
            message = f"reached within epsilon {s.epsilon:g} in {out.steps} steps"
        elif out.outcome == PREEMPTED:
            message = f"pre-empted by a newer goal after {out.steps} steps"
        else:
            message = f"step budget of {s.max_steps} exhausted before reaching epsilon " \
                      f"{s.epsilon:g}"
        message += f" (position error {out.position_error:.4f} m, orientation error " \
                   f"{out.orientation_error:.4f} rad)"
        self._log.info(f"goal {goal.stamp_ns}: {message}")
        self._report(goal.stamp_ns, goal.frame_id, out.outcome, message, success=out.success,
                     steps=out.steps, position_error=out.position_error,
                     orientation_error=out.orientation_error,
                     final_stamp_ns=out.final_state.stamp_ns,
                     final_joints=out.final_state.joint_positions,
                     start_joints=out.start_state.joint_positions)
