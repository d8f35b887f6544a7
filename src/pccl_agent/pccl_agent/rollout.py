"""One episode of the reach task against any ``Arm``: shared by training, evaluation and
serving, so all three step the arm the same way."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pccl_agent.ddpg import DDPG
from pccl_agent.task import ReachTask
from pccl_msgs_py.arm import Arm
from pccl_sim_bridge.goal_sampler import Goal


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


def run_episode(task: ReachTask, agent: DDPG, arm: Arm, goal: Goal, epsilon: float,
                explore: bool, rng: np.random.Generator | None, collect: bool
                ) -> EpisodeResult:
    """Reset, then step towards ``goal`` until success at ``epsilon`` or the horizon."""
    desired7 = np.concatenate([goal.position, goal.quat_xyzw])
    goal_vec = task.encode_pose(desired7)
    state = arm.reset()
    state_vec = task.state_vector(state)
    rows: dict[str, list] = {k: [] for k in replay_fields(task)} if collect else {}
    success = False
    steps = 0
    for steps in range(1, task.config.max_steps + 1):  # noqa: B007 - read after the loop
        obs = task.observation(state_vec, goal_vec, epsilon)
        action = agent.act(obs, explore=explore, rng=rng)
        next_state = arm.step(task.action_to_increment(action, state.joint_positions))
        next_vec = task.state_vector(next_state)
        achieved7 = task.pose7(next_state)
        reward, success_arr = task.compute_reward(achieved7, desired7, epsilon)
        success = bool(success_arr)
        if collect:
            for key, value in (("state", state_vec), ("next_state", next_vec),
                               ("goal", goal_vec), ("epsilon", epsilon), ("action", action),
                               ("reward", float(reward)), ("done", float(success)),
                               ("achieved_next", achieved7), ("desired", desired7)):
                rows[key].append(value)
        state, state_vec = next_state, next_vec
        if success:
            break
    d_pos, d_orient = (float(d) for d in task.distances(task.pose7(state), desired7))
    transitions = {k: np.asarray(v) for k, v in rows.items()} if collect else {}
    return EpisodeResult(success, steps, d_pos, d_orient, transitions)
