"""Reach one goal pose after another with a trained policy, from wherever the arm is.

The serving counterpart of an evaluation episode, ROS-free and MuJoCo-free: it drives any
``Arm`` with the same stepping loop as training (``rollout.reach_steps``). Unlike an episode
it does not reset: it first asks the arm for its current state with a zero increment (arms
answer one without moving) and starts there, the way a grasp or push system chains poses.
``reset_each_goal`` restores the training start (the paper's initial pose) before each goal.

The policy is asked for the task's aim (``task.aim_fraction`` x epsilon; 1 x by default,
as in training): it is the UVFA input and the stop test on the arm's readings, and a goal
the arm already reads within it succeeds after 0 steps. A reach is reported on epsilon
itself: a reach that ends within epsilon but short of the aim (out of steps) is reached.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pccl_agent.training.policy import TrainedPolicy
from pccl_agent.training.rollout import reach_steps
from pccl_msgs_py.arm import Arm, ArmState
from pccl_msgs_py.contract import NUM_JOINTS

REACHED, BUDGET_EXHAUSTED, PREEMPTED = "reached", "budget_exhausted", "preempted"
"""How a reach ended: within epsilon, out of steps short of it, or stopped for another goal."""


@dataclass(frozen=True)
class ReachOutcome:
    """One reach: how it ended, its length and its final errors."""

    outcome: str
    """REACHED, BUDGET_EXHAUSTED or PREEMPTED."""
    success: bool
    """The final state is within epsilon of the goal (position and orientation)."""
    steps: int
    """Policy steps taken (the zero-increment state query not counted)."""
    position_error: float
    """Distance (m) of tool0 from the goal position at the final state."""
    orientation_error: float
    """Orientation distance (rad) at the final state, in the run's ``orientation_distance``."""
    final_state: ArmState
    """The arm state the errors were measured at."""
    start_state: ArmState
    """The arm state the reach started from (the answer to the zero increment, or reset)."""


class Reacher:
    """A trained policy bound to an arm, with a default step budget."""

    def __init__(self, policy: TrainedPolicy, arm: Arm, max_steps: int | None = None,
                 reset_each_goal: bool = False) -> None:
        self.policy = policy
        self.arm = arm
        self.max_steps = policy.config.task.max_steps if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        self.reset_each_goal = reset_each_goal

    def current_state(self) -> ArmState:
        """Where the arm is now: the answer to a zero increment (it does not move)."""
        return self.arm.step(np.zeros(NUM_JOINTS))

    def reach(self, desired7: np.ndarray, epsilon: float, max_steps: int | None = None,
              should_stop: Callable[[], bool] | None = None) -> ReachOutcome:
        """Step towards ``desired7`` (7,) = position + unit quat xyzw until the reading is
        within the task's aim for ``epsilon`` (``ReachTask.aim``: the policy's epsilon input
        and the stop test), ``max_steps`` steps, or ``should_stop()`` (asked before the
        first step and after each step; the step in flight always completes). Success is
        the final reading within ``epsilon`` itself."""
        task = self.policy.task
        desired7 = np.asarray(desired7, dtype=np.float64)
        budget = self.max_steps if max_steps is None else int(max_steps)
        if budget < 1:
            raise ValueError(f"max_steps must be >= 1, got {budget}")
        state = start = self.arm.reset() if self.reset_each_goal else self.current_state()
        aim = task.aim(epsilon)
        _, already = task.compute_reward(task.pose7(state), desired7, aim)
        success, steps = bool(already), 0
        if success:
            outcome = REACHED
        elif should_stop is not None and should_stop():
            outcome = PREEMPTED  # stopped while the arm was being asked where it is
        else:
            outcome = BUDGET_EXHAUSTED

        def act(obs: np.ndarray) -> np.ndarray:
            return self.policy.agent.act(obs, explore=False)

        if outcome == BUDGET_EXHAUSTED:
            for steps, rec in enumerate(
                    reach_steps(task, act, self.arm, state, desired7, aim, budget), 1):
                state, success = rec.next_state, rec.success
                if success:
                    outcome = REACHED
                    break
                if steps < budget and should_stop is not None and should_stop():
                    outcome = PREEMPTED  # (a stop asked on the last step changes nothing)
                    break
        d_pos, d_orient = (float(d) for d in task.distances(task.pose7(state), desired7))
        success = d_pos <= epsilon and d_orient <= epsilon
        if success and outcome == BUDGET_EXHAUSTED:
            outcome = REACHED  # inside the tolerance, if not inside the aim
        return ReachOutcome(outcome, success, steps, d_pos, d_orient, state, start)
