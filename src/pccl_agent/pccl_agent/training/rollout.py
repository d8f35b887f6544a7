"""One episode of the reach task against any ``Arm``: shared by training, evaluation and
serving, so all three step the arm the same way."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from pccl_agent.algos.ddpg import DDPG
from pccl_agent.task.goals import Goal
from pccl_agent.task.reach import ReachTask
from pccl_msgs_py.arm import Arm, ArmState


@dataclass
class EpisodeResult:
    """One rollout: whether and when it succeeded, and its final errors."""

    success: bool
    steps: int
    final_pos_err: float
    final_orient_err: float
    transitions: dict[str, np.ndarray] = field(default_factory=dict)


def replay_fields(task: ReachTask) -> dict[str, tuple[int, ...]]:
    """Per-transition layout: enough to rebuild obs and to relabel goals and epsilon."""
    return {"state": (task.state_dim,), "next_state": (task.state_dim,),
            "goal": (task.goal_dim,), "epsilon": (), "action": (task.act_dim,),
            "reward": (), "done": (), "achieved_next": (7,), "desired": (7,)}


@dataclass
class StepRecord:
    """One step of a reach: what the policy saw and did, and what the arm answered."""

    state_vec: np.ndarray  # (state_dim,) before the step
    action: np.ndarray  # (act_dim,) in [-1, 1]
    next_state: ArmState  # the arm's answer
    next_vec: np.ndarray  # (state_dim,) of the answer
    achieved7: np.ndarray  # (7,) tool pose of the answer
    reward: np.ndarray  # () the task's reward for the answer
    success: bool  # the answer is within epsilon of the goal


def reach_steps(task: ReachTask, act: Callable[[np.ndarray], np.ndarray], arm: Arm,
                state: ArmState, desired7: np.ndarray, epsilon: float, max_steps: int
                ) -> Iterator[StepRecord]:
    """Step ``arm`` from ``state`` towards ``desired7`` with ``act(obs)`` until success at
    ``epsilon`` (the last record yielded) or ``max_steps`` steps.

    The one stepping loop of training, evaluation and serving. A consumer may stop early
    (serving pre-empts a goal this way); the arm is then at the last yielded state.
    """
    goal_vec = task.encode_pose(desired7)
    state_vec = task.state_vector(state)
    tool7 = task.pose7(state)
    for _ in range(max_steps):
        obs = task.observation(state_vec, goal_vec, epsilon)
        action = act(obs)
        next_state = arm.step(task.action_to_increment(action, state.joint_positions,
                                                        tool7, desired7))
        next_vec = task.state_vector(next_state)
        achieved7 = task.pose7(next_state)
        reward, success_arr = task.compute_reward(achieved7, desired7, epsilon)
        success = bool(success_arr)
        yield StepRecord(state_vec, action, next_state, next_vec, achieved7, reward, success)
        if success:
            return
        state, state_vec, tool7 = next_state, next_vec, achieved7


def move_to_joints(arm: Arm, state: ArmState, target: np.ndarray, max_step: float
                   ) -> ArmState:
    """Drive ``arm`` from ``state`` to the joint angles ``target`` (6,) in straight joint
    moves of at most ``max_step`` rad per joint; returns where it ended.

    The number of moves is fixed up front (the largest gap over ``max_step``, rounded up),
    so an arm that lags (the dynamic sim) cannot keep this looping: it starts wherever the
    last move left it.
    """
    target = np.asarray(target, dtype=np.float64)
    gap = float(np.max(np.abs(target - state.joint_positions)))
    for _ in range(int(np.ceil(gap / max_step - 1e-9))):
        state = arm.step(np.clip(target - state.joint_positions, -max_step, max_step))
    return state


def run_episode(task: ReachTask, agent: DDPG, arm: Arm, goal: Goal, epsilon: float,
                explore: bool, rng: np.random.Generator | None, collect: bool,
                start_joints: np.ndarray | None = None,
                true_pose: Callable[[], np.ndarray] | None = None) -> EpisodeResult:
    """Reset, then step towards ``goal`` until success at ``epsilon`` or the horizon.

    With ``start_joints`` the arm is first driven there from the reset pose
    (``move_to_joints``); those moves are not part of the episode. With ``true_pose`` (the
    simulator's exact tool pose, ``train.reward_on_true_pose``) rewards, done and success
    are judged on it; the reach still stops at the first reading within ``epsilon``.
    """
    desired7 = np.concatenate([goal.position, goal.quat_xyzw])
    goal_vec = task.encode_pose(desired7)
    state = arm.reset()
    if start_joints is not None:
        state = move_to_joints(arm, state, start_joints, task.config.action_scale)
    rows: dict[str, list] = {k: [] for k in replay_fields(task)} if collect else {}
    success = False
    steps = 0
    final7 = task.pose7(state)

    def act(obs: np.ndarray) -> np.ndarray:
        return agent.act(obs, explore=explore, rng=rng)

    for steps, rec in enumerate(  # noqa: B007 - read after the loop
            reach_steps(task, act, arm, state, desired7, epsilon, task.config.max_steps), 1):
        achieved7, reward, reached = rec.achieved7, rec.reward, rec.success
        if true_pose is not None:
            achieved7 = true_pose()
            reward, truly = task.compute_reward(achieved7, desired7, epsilon)
            reached = bool(truly)
        if collect:
            for key, value in (("state", rec.state_vec), ("next_state", rec.next_vec),
                               ("goal", goal_vec), ("epsilon", epsilon),
                               ("action", rec.action), ("reward", float(reward)),
                               ("done", float(reached)), ("achieved_next", achieved7),
                               ("desired", desired7)):
                rows[key].append(value)
        state, success, final7 = rec.next_state, reached, achieved7
    d_pos, d_orient = (float(d) for d in task.distances(final7, desired7))
    transitions = {k: np.asarray(v) for k, v in rows.items()} if collect else {}
    return EpisodeResult(success, steps, d_pos, d_orient, transitions)
