"""Episodes of the reach task on k in-process arms at once: one batched policy forward pass,
one batched task step and one batched arm step per time step for every arm still running.

The same rules as ``rollout.run_episode`` (observation, action to increment, reward, success,
the first success ends an episode), applied to (k, ...) arrays; an arm whose episode ended
drops out of the batch, so episodes of different lengths cost no padding. A test holds the
transitions equal to k one-arm episodes under the same actions.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pccl_agent.algos.ddpg import DDPG
from pccl_agent.task.goals import Goal
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.rollout import EpisodeResult, replay_fields


class BatchReading(Protocol):
    """What a batch of arms answers: row i for the i-th index asked for."""

    joint_positions: np.ndarray  # (k, 6)
    pose7: np.ndarray  # (k, 7)


class ArmBatch(Protocol):
    """Arms stepped together by index (``pccl_sim_bridge.arm_batch.InProcessArmBatch``)."""

    n: int

    def reset(self, indices: np.ndarray) -> BatchReading: ...
    def step(self, indices: np.ndarray, increments: np.ndarray) -> BatchReading: ...
    def true_tool_pose7(self, indices: np.ndarray) -> np.ndarray: ...


def run_episodes(task: ReachTask, agent: DDPG, arms: ArmBatch, goals: list[Goal],
                 epsilon: float, explore: bool, rng: np.random.Generator | None,
                 collect: bool, reward_on_true_pose: bool = False,
                 start_joints: list[np.ndarray | None] | None = None) -> list[EpisodeResult]:
    """One episode per goal, arm i towards ``goals[i]`` (len(goals) <= arms.n), from the
    reset pose until success at ``epsilon`` or the horizon; results in goal order. With
    ``reward_on_true_pose`` rewards, done and success are judged on the arms' true tool
    poses, while an arm still stops at its first reading within ``epsilon``. With
    ``start_joints`` (one entry per goal, None for the reset pose) the arms are first
    driven there (``move_batch_to_joints``); those moves are not part of the episodes."""
    k = len(goals)
    if not 1 <= k <= arms.n:
        raise ValueError(f"need 1..{arms.n} goals for {arms.n} arms, got {k}")
    horizon = task.config.max_steps
    desired7 = np.stack([np.concatenate([g.position, g.quat_xyzw]) for g in goals])  # (k, 7)
    goal_vec = task.encode_pose(desired7)  # (k, goal_dim)
    reading = arms.reset(np.arange(k))
    if start_joints is not None and any(q is not None for q in start_joints):
        targets = np.stack([reading.joint_positions[i] if q is None else np.asarray(q)
                            for i, q in enumerate(start_joints)])
        reading = move_batch_to_joints(arms, reading, targets, task.config.action_scale)
    joints, pose7 = reading.joint_positions, reading.pose7  # (k, 6), (k, 7)
    state_vec = np.concatenate([task.encode_pose(pose7), joints], axis=1)  # (k, state_dim)
    fields = replay_fields(task)
    store = {name: np.zeros((k, horizon, *shape)) for name, shape in fields.items()} \
        if collect else {}
    steps = np.zeros(k, dtype=np.int64)
    success = np.zeros(k, dtype=bool)
    true_final = pose7.copy()  # the judged pose of each arm's last step
    active = np.arange(k)
    for t in range(horizon):
        obs = task.observation(state_vec[active], goal_vec[active], epsilon)
        actions = agent.act(obs, explore=explore, rng=rng)  # (m, 6): one forward pass
        increments = task.action_to_increments(actions, joints[active], pose7[active],
                                               desired7[active])
        reading = arms.step(active, increments)
        next_joints, next_pose7 = reading.joint_positions, reading.pose7
        next_vec = np.concatenate([task.encode_pose(next_pose7), next_joints], axis=1)
        reward, reached = task.compute_reward(next_pose7, desired7[active], epsilon)
        judged7, truly = next_pose7, reached
        if reward_on_true_pose:
            judged7 = arms.true_tool_pose7(active)
            reward, truly = task.compute_reward(judged7, desired7[active], epsilon)
        if collect:
            for name, value in (("state", state_vec[active]), ("next_state", next_vec),
                                ("goal", goal_vec[active]), ("epsilon", epsilon),
                                ("action", actions), ("reward", reward),
                                ("done", truly.astype(np.float64)),
                                ("achieved_next", judged7),
                                ("desired", desired7[active])):
                store[name][active, t] = value
        steps[active] = t + 1
        joints[active], pose7[active], state_vec[active] = next_joints, next_pose7, next_vec
        success[active] = truly
        true_final[active] = judged7
        active = active[~reached]  # the reading decides when a reach stops
        if not len(active):
            break
    d_pos, d_orient = task.distances(true_final, desired7)
    return [EpisodeResult(bool(success[i]), int(steps[i]), float(d_pos[i]), float(d_orient[i]),
                          {name: arr[i, :steps[i]] for name, arr in store.items()})
            for i in range(k)]


def move_batch_to_joints(arms: ArmBatch, reading: BatchReading, targets: np.ndarray,
                         max_step: float) -> BatchReading:
    """Drive arms 0..k-1 from ``reading`` to the joint angles ``targets`` (k, 6) in straight
    joint moves of at most ``max_step`` rad per joint, all arms together (one already there
    gets zero increments), as ``rollout.move_to_joints`` does for one arm; the number of
    moves is fixed up front by the largest gap, so a lagging arm cannot keep it looping."""
    indices = np.arange(len(targets))
    gap = float(np.max(np.abs(targets - reading.joint_positions)))
    for _ in range(int(np.ceil(gap / max_step - 1e-9))):
        reading = arms.step(indices, np.clip(targets - reading.joint_positions,
                                             -max_step, max_step))
    return reading
