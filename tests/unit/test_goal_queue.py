"""GoalQueue: one report per goal received, in order; queue, pre-emption, rejections and arm
failures, without ROS. The reacher and validator here are small stand-ins with the real
ones' interfaces (the ROS tests in tests/ros/test_serve.py drive the real ones)."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.serving.goal_queue import (
    ARM_ERROR,
    BUDGET_EXHAUSTED,
    PREEMPTED,
    REACHED,
    REJECTED,
    GoalQueue,
    ReachReport,
    ServeSettings,
)
from pccl_agent.serving.reacher import ReachOutcome
from pccl_agent.task.validation import GoalCheck
from pccl_msgs_py.arm import ArmState, ArmTimeoutError

POSE = ([0.4, -0.3, 0.3], [0.0, 0.0, 0.0, 1.0])


def _state(stamp: int) -> ArmState:
    return ArmState(np.full(6, 0.1 * stamp), np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), stamp)


class Validator:
    """Accepts every goal in base_link, refuses any other frame."""

    def check(self, frame, position, quat_xyzw) -> GoalCheck:
        if frame != "base_link":
            return GoalCheck(False, f"frame_id '{frame}' is not base_link")
        return GoalCheck(True, "", np.asarray(position, float), np.asarray(quat_xyzw, float))


class Reacher:
    """Ends each reach as told; ``during`` runs inside the reach (a goal arriving mid-reach)."""

    def __init__(self, outcome: str = REACHED, fail: Exception | None = None) -> None:
        self.outcome, self.fail, self.during, self.calls = outcome, fail, None, 0

    def reach(self, desired7, epsilon, max_steps, should_stop):
        self.calls += 1
        if self.fail is not None:
            raise self.fail
        if self.during is not None:
            self.during()
        outcome = PREEMPTED if should_stop() else self.outcome
        return ReachOutcome(outcome, outcome == REACHED, 7, 0.001, 0.002, _state(self.calls),
                            _state(0))


class Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, message: str) -> None:
        self.lines.append(message)

    warning = error = info


def _queue(reacher: Reacher, policy: str = "queue", size: int = 2):
    reports: list[ReachReport] = []
    queue = GoalQueue(reacher, Validator(), ServeSettings(0.02, 50, policy, size),
                      reports.append, Log())
    return queue, reports


def test_goals_wait_their_turn_and_a_full_queue_rejects_without_reaching() -> None:
    reacher = Reacher()
    queue, reports = _queue(reacher, size=2)
    for stamp in (1, 2, 3):
        queue.offer(stamp, "base_link", *POSE)
    assert [(r.goal_stamp_ns, r.outcome) for r in reports] == [(3, REJECTED)]
    assert "queue full" in reports[0].message and reacher.calls == 0
    while queue.has_pending():
        queue.run_next()
    assert [(r.goal_stamp_ns, r.outcome) for r in reports[1:]] == [(1, REACHED), (2, REACHED)]
    assert reports[1].values()["success"] == "true" and reports[1].severity == "OK"


def test_an_invalid_goal_is_rejected_with_its_reason_and_never_reached() -> None:
    reacher = Reacher()
    queue, reports = _queue(reacher)
    queue.offer(5, "map", *POSE)
    assert reports[0].outcome == REJECTED and "frame_id 'map'" in reports[0].message
    assert "arm not moved" in reports[0].message and reports[0].severity == "ERROR"
    assert not queue.has_pending() and reacher.calls == 0


def test_preempt_replaces_a_waiting_goal_and_stops_the_running_one() -> None:
    reacher = Reacher(outcome=BUDGET_EXHAUSTED)
    queue, reports = _queue(reacher, policy="preempt")
    queue.offer(1, "base_link", *POSE)
    queue.offer(2, "base_link", *POSE)  # 1 never started: pre-empted at once
    assert [(r.goal_stamp_ns, r.outcome) for r in reports] == [(1, PREEMPTED)]
    reacher.during = lambda: queue.offer(3, "base_link", *POSE)  # arrives mid-reach
    queue.run_next()
    assert (reports[-1].goal_stamp_ns, reports[-1].outcome) == (2, PREEMPTED)
    reacher.during = None
    queue.run_next()
    assert (reports[-1].goal_stamp_ns, reports[-1].outcome) == (3, BUDGET_EXHAUSTED)
    assert reports[-1].severity == "WARN"


def test_an_arm_failure_is_reported_and_serving_goes_on_unless_shutting_down() -> None:
    reacher = Reacher(fail=ArmTimeoutError("joint_states silent"))
    queue, reports = _queue(reacher)
    queue.offer(1, "base_link", *POSE)
    queue.run_next()
    assert reports[-1].outcome == ARM_ERROR and "joint_states silent" in reports[-1].message
    queue.offer(2, "base_link", *POSE)
    with pytest.raises(ArmTimeoutError):
        queue.run_next(shutting_down=lambda: True)


def test_abandoning_answers_every_waiting_goal() -> None:
    queue, reports = _queue(Reacher(), size=5)
    for stamp in (1, 2):
        queue.offer(stamp, "base_link", *POSE)
    queue.abandon_pending("no arm node")
    assert [(r.goal_stamp_ns, r.outcome) for r in reports] == [(1, ARM_ERROR), (2, ARM_ERROR)]
    assert all("no arm node" in r.message for r in reports) and not queue.has_pending()


def test_an_unknown_goal_policy_is_refused() -> None:
    with pytest.raises(ValueError, match="goal_policy"):
        _queue(Reacher(), policy="lifo")
