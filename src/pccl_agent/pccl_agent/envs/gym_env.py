"""The reach task as a Gymnasium goal-conditioned env, for off-the-shelf RL libraries
(Stable-Baselines3 + HER, etc.): the same ``ReachTask``, ``InProcessArm`` and ``GoalSampler``
the trainer uses, so rewards, success and increments are the project's own.

Register and make (gymnasium 1.x has no plugin entry points, so a module must be imported
for its registration to run; ``import pccl_agent`` alone stays light)::

    import gymnasium
    import pccl_agent.envs.gym_env  # noqa: F401  registers PcclReach-v0
    env = gymnasium.make("PcclReach-v0", reward="sparse", epsilon=0.05)
    # or without the import: gymnasium.make("pccl_agent.envs.gym_env:PcclReach-v0", ...)

The goal-env contract (gymnasium-robotics ``GoalEnv``, which gymnasium 1.x no longer
ships): observations are dicts ``observation`` (the paper's state: tool pose in the
encoding, then the six joint angles), ``achieved_goal`` and ``desired_goal`` (poses in
the encoding), all float64; ``compute_reward(achieved_goal, desired_goal, info)`` is
vectorized over leading axes and gives exactly the reward ``step`` returned for the same
goals, because ``step`` computes its reward, success and errors from the goal vectors it
returns. Epsilon (success threshold, and the dense reward's success bonus) is the env's
``epsilon`` unless ``info['epsilon']`` overrides it; every step's info carries it, so HER
relabelling keeps each transition's precision.

Episodes end at the first success (``terminated``) or after ``max_steps`` steps
(``truncated``, done by the env itself; ``gymnasium.make(..., max_episode_steps=N)`` can
only add a shorter TimeLimit on top). ``reset(seed=...)`` seeds the goals and the
simulator's sensor noise; ``reset(options={"goal": pose})`` reaches a given pose (a
``Goal`` or a (7,) position + quaternion xyzw) instead of a sampled one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from pccl_agent.task.goals import Goal, GoalSampler, GoalSamplerConfig
from pccl_agent.task.reach import ReachTask, TaskConfig
from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import NUM_JOINTS, POSITION_LIMITS
from pccl_sim_bridge.kinematics import UR5eKinematics

ENV_ID = "PcclReach-v0"
POSITION_BOUND = 1.5
"""|x|, |y|, |z| bound of tool0 in base_link (m): the UR5e reaches < 1.35 m from its base."""
JOINT_MARGIN = 0.5
"""Reported joint angles may pass the joint limits by sensor noise: this much slack (rad),
plus 10 noise standard deviations."""
QUAT_BOUND = 1.0 + 1e-6
"""Unit quaternion components, with room for rounding."""


class PcclReachEnv(gymnasium.Env[dict[str, np.ndarray], np.ndarray]):
    """UR5e 6-D pose reaching (the paper's task) with a fixed precision ``epsilon``.

    Args:
        reward: 'dense' (1 on success else -(0.5 d_pos + 0.5 d_orient)) or 'sparse'.
        epsilon: success threshold on both distances (m and rad); settable later.
        arm_mode: simulator mode, 'kinematic' (ideal tracking, fast) or 'dynamic'.
        max_steps: steps per episode before truncation (the paper's 100).
        encoding: orientation in observation and goals, 'rpy' (paper) or 'quat'.
        orientation_distance: 'geodesic' or 'euler' (see TaskConfig).
        wrist_coupling: wrist_1 follows shoulder_lift and elbow (the paper's default).
        wrist_coupling_rule: 'paper' (the paper's equation) or 'planar' (no jump; see
            goal_sampler.WRIST_COUPLING_RULES); the goals use the same rule.
        position_noise_std: Gaussian noise on reported joint angles (rad).
        goal_config: goal sampling box etc.; default GoalSamplerConfig (coupling as above).
        step_scaling: 'fixed' (the paper: an action of 1 is pi/6 rad) or 'goal_distance'
            (an action of 1 is 1.5 x (d_pos + d_orient) rad within [0.001, pi/6]; see
            TaskConfig.step_scaling).
        render_mode: only None (no rendering).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's API

    def __init__(self, reward: str = "dense", epsilon: float = 0.05,
                 arm_mode: str = "kinematic", max_steps: int = 100, encoding: str = "rpy",
                 orientation_distance: str = "geodesic", wrist_coupling: bool = True,
                 position_noise_std: float = 0.0,
                 goal_config: GoalSamplerConfig | None = None,
                 wrist_coupling_rule: str = "paper",
                 step_scaling: str = "fixed",
                 render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ValueError(f"{ENV_ID} does not render; render_mode must be None, "
                             f"got {render_mode!r}")
        self.task = ReachTask(TaskConfig(
            reward=reward, encoding=encoding, orientation_distance=orientation_distance,
            max_steps=max_steps, wrist_coupling=wrist_coupling, step_scaling=step_scaling,
            wrist_coupling_rule=wrist_coupling_rule))
        goal_config = goal_config or GoalSamplerConfig(wrist_coupling=wrist_coupling,
                                                       wrist_coupling_rule=wrist_coupling_rule)
        if goal_config.wrist_coupling != wrist_coupling:
            raise ValueError("goal_config.wrist_coupling and wrist_coupling must agree")
        if wrist_coupling and goal_config.wrist_coupling_rule != wrist_coupling_rule:
            raise ValueError("goal_config.wrist_coupling_rule and wrist_coupling_rule must agree")
        self.epsilon = epsilon
        kinematics = UR5eKinematics()
        self.arm = make_inprocess_arm(
            inprocess_sim_config(arm_mode, seed=0, position_noise_std=position_noise_std),
            kinematics)
        self.goal_sampler = GoalSampler(goal_config, kinematics)
        self.render_mode = render_mode
        self.max_steps = int(max_steps)

        goal_low, goal_high = self._goal_bounds()
        joint_slack = JOINT_MARGIN + 10.0 * position_noise_std
        state_low = np.concatenate([goal_low, POSITION_LIMITS[:, 0] - joint_slack])
        state_high = np.concatenate([goal_high, POSITION_LIMITS[:, 1] + joint_slack])
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(state_low, state_high, dtype=np.float64),
            "achieved_goal": spaces.Box(goal_low, goal_high, dtype=np.float64),
            "desired_goal": spaces.Box(goal_low, goal_high, dtype=np.float64),
        })
        self.action_space = spaces.Box(-1.0, 1.0, shape=(NUM_JOINTS,), dtype=np.float32)

        self._state: ArmState | None = None
        self._goal_vec = np.zeros(self.task.goal_dim)
        self._steps = 0
        self._sim_seeded = False

    @classmethod
    def from_config(cls, config: Any, epsilon: float | None = None,
                    **kwargs: Any) -> PcclReachEnv:
        """The env of a run's ExperimentConfig (task, goals, arm mode); epsilon = its e_m."""
        task = config.task
        return cls(reward=task.reward,
                   epsilon=config.final_precision if epsilon is None else epsilon,
                   arm_mode=config.train.arm_mode, max_steps=task.max_steps,
                   encoding=task.encoding, orientation_distance=task.orientation_distance,
                   wrist_coupling=task.wrist_coupling, goal_config=config.goals,
                   wrist_coupling_rule=task.wrist_coupling_rule, **kwargs)

    def _goal_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        pos = np.full(3, POSITION_BOUND)
        if self.task.config.encoding == "rpy":
            orient = np.array([math.pi, math.pi / 2, math.pi])
        else:
            orient = np.full(4, QUAT_BOUND)
        high = np.concatenate([pos, orient])
        return -high, high

    # -- precision -------------------------------------------------------------------------
    @property
    def epsilon(self) -> float:
        """Success threshold (m and rad); set it between episodes to run a curriculum."""
        return self._epsilon

    @epsilon.setter
    def epsilon(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"epsilon must be a finite number > 0, got {value}")
        self._epsilon = value

    # -- the goal-env contract ----------------------------------------------------------
    def _epsilon_of(self, info: Any) -> float | np.ndarray:
        """The env's epsilon, or info['epsilon'] (one dict, or an array/list of dicts)."""
        if isinstance(info, Mapping):
            return float(info.get("epsilon", self._epsilon))
        if isinstance(info, (np.ndarray, Sequence)) and not isinstance(info, (str, bytes)):
            arr = np.asarray(info, dtype=object)
            if arr.size and all(isinstance(i, Mapping) and "epsilon" in i for i in arr.flat):
                return np.array([i["epsilon"] for i in arr.flat],
                                dtype=np.float64).reshape(arr.shape)
        return self._epsilon

    def _evaluate(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
        achieved7 = self.task.decode_pose(achieved_goal)
        desired7 = self.task.decode_pose(desired_goal)
        return self.task.compute_reward(achieved7, desired7, self._epsilon_of(info))

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: Any) -> np.ndarray | float:
        """Reward of goal vectors (..., goal_dim): a float for one pair, else (...,)."""
        reward, _ = self._evaluate(achieved_goal, desired_goal, info)
        return float(reward) if np.ndim(reward) == 0 else reward

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                           info: Any) -> np.ndarray | bool:
        """Success at the precision (episodes end at the first success)."""
        _, success = self._evaluate(achieved_goal, desired_goal, info)
        return bool(success) if np.ndim(success) == 0 else success

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                          info: Any) -> np.ndarray | bool:
        """Never from the goals: truncation is the step count only."""
        shape = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
        return False if shape == () else np.zeros(shape, dtype=bool)

    # -- episode ----------------------------------------------------------------------------
    def _observation(self) -> dict[str, np.ndarray]:
        assert self._state is not None
        state_vec = self.task.state_vector(self._state)
        return {"observation": state_vec,
                "achieved_goal": state_vec[:self.task.goal_dim].copy(),
                "desired_goal": self._goal_vec.copy()}

    def _info(self, obs: dict[str, np.ndarray], success: bool) -> dict[str, Any]:
        achieved7 = self.task.decode_pose(obs["achieved_goal"])
        desired7 = self.task.decode_pose(obs["desired_goal"])
        d_pos, d_orient = self.task.distances(achieved7, desired7)
        return {"is_success": bool(success), "position_error": float(d_pos),
                "orientation_error": float(d_orient), "epsilon": self._epsilon,
                "steps": self._steps}

    def _goal_from_options(self, options: dict[str, Any] | None) -> np.ndarray | None:
        if not options or options.get("goal") is None:
            return None
        goal = options["goal"]
        if isinstance(goal, Goal):
            return np.concatenate([goal.position, goal.quat_xyzw])
        pose7 = np.asarray(goal, dtype=np.float64)
        norm = np.linalg.norm(pose7[3:]) if pose7.shape == (7,) else 0.0
        if pose7.shape != (7,) or not np.all(np.isfinite(pose7)) or norm < 1e-9:
            raise ValueError("options['goal'] must be a Goal or 7 finite numbers: position "
                             "(m) and a nonzero quaternion xyzw")
        return np.concatenate([pose7[:3], pose7[3:] / norm])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not self._sim_seeded:
            # The simulator's noise stream follows the env's seed (one draw per seeding).
            self.arm.reseed(int(self.np_random.integers(2**63 - 1)))
            self._sim_seeded = True
        self.goal_sampler.rng = self.np_random
        desired7 = self._goal_from_options(options)
        if desired7 is None:
            goal = self.goal_sampler.sample()
            desired7 = np.concatenate([goal.position, goal.quat_xyzw])
        self._goal_vec = self.task.encode_pose(desired7)
        self._state = self.arm.reset()
        self._steps = 0
        obs = self._observation()
        _, success = self._evaluate(obs["achieved_goal"], obs["desired_goal"], None)
        return obs, self._info(obs, bool(success))

    def step(self, action: np.ndarray
             ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        increment = self.task.action_to_increment(
            np.asarray(action, dtype=np.float64), self._state.joint_positions,
            self.task.pose7(self._state), self.task.decode_pose(self._goal_vec))
        self._state = self.arm.step(increment)
        self._steps += 1
        obs = self._observation()
        info = {"epsilon": self._epsilon}
        reward, success = self._evaluate(obs["achieved_goal"], obs["desired_goal"], info)
        terminated = bool(success)
        truncated = not terminated and self._steps >= self.max_steps
        return obs, float(reward), terminated, truncated, self._info(obs, terminated)

    def render(self) -> None:
        """No rendering (render_modes is empty)."""
        return None

    def close(self) -> None:
        self.arm.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="pccl_agent.envs.gym_env:PcclReachEnv")
