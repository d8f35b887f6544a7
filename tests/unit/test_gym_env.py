"""PcclReachEnv: Gymnasium's env checker, registration, seeding, the goal-env reward
contract (step reward == compute_reward on the returned goals), termination, truncation."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pccl_agent.config import ExperimentConfig
from pccl_agent.envs.gym_env import ENV_ID, PcclReachEnv
from pccl_agent.task.goals import Goal
from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.kinematics import UR5eKinematics


def checked(env: gymnasium.Env, allowed: tuple[str, ...] = ()) -> None:
    """check_env, failing on any warning it raises except the ``allowed`` ones."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    unexpected = [str(w.message) for w in caught
                  if not any(a in str(w.message) for a in allowed)]
    assert unexpected == []


@pytest.mark.parametrize("encoding", ["rpy", "quat"])
def test_check_env_passes_on_the_raw_env(encoding: str) -> None:
    env = PcclReachEnv(encoding=encoding)
    checked(env, allowed=("not having a spec",))  # a bare env has no spec to re-make
    dims = 6 if encoding == "rpy" else 7
    assert env.observation_space["desired_goal"].shape == (dims,)
    assert env.observation_space["observation"].shape == (dims + 6,)
    assert env.action_space.shape == (6,)


def test_gymnasium_make_registers_and_passes_check_env() -> None:
    env = gymnasium.make(ENV_ID, reward="sparse", epsilon=0.1)
    assert env.unwrapped.task.config.reward == "sparse"
    assert env.unwrapped.epsilon == 0.1
    checked(env.unwrapped)
    checked(env, allowed=("different from the unwrapped",))
    env.close()
    # The module:id form needs no import of ours first.
    env = gymnasium.make(f"pccl_agent.envs.gym_env:{ENV_ID}", encoding="quat")
    assert env.unwrapped.task.config.encoding == "quat"
    env.close()


def test_seeded_reset_is_deterministic() -> None:
    a, b = PcclReachEnv(position_noise_std=0.01), PcclReachEnv(position_noise_std=0.01)
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 6)).astype(np.float32)

    def rollout(env: PcclReachEnv, seed: int | None) -> list[dict[str, np.ndarray]]:
        obs = [env.reset(seed=seed)[0]]
        obs += [env.step(act)[0] for act in actions]
        return obs

    first, second = rollout(a, 7), rollout(b, 7)
    for o1, o2 in zip(first, second, strict=True):
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
    # The next unseeded episode continues the seeded streams identically too.
    for o1, o2 in zip(rollout(a, None), rollout(b, None), strict=True):
        np.testing.assert_array_equal(o1["observation"], o2["observation"])
        np.testing.assert_array_equal(o1["desired_goal"], o2["desired_goal"])
    other = rollout(b, 8)
    assert not np.array_equal(other[0]["desired_goal"], first[0]["desired_goal"])
    assert not np.array_equal(other[0]["observation"], first[0]["observation"])  # noise


@pytest.mark.parametrize("reward", ["dense", "sparse"])
def test_step_reward_equals_compute_reward(reward: str) -> None:
    env = PcclReachEnv(reward=reward, epsilon=0.1, max_steps=20)
    env.action_space.seed(3)
    achieved, desired, infos, rewards = [], [], [], []
    obs, _ = env.reset(seed=3)
    for _ in range(60):
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(r, float)
        assert r == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert terminated == env.compute_terminated(obs["achieved_goal"],
                                                    obs["desired_goal"], info)
        assert info["is_success"] == terminated
        assert info["epsilon"] == 0.1
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(r)
        if terminated or truncated:
            obs, _ = env.reset()
    batch = env.compute_reward(np.stack(achieved), np.stack(desired), np.array(infos))
    assert batch.shape == (60,)
    np.testing.assert_allclose(batch, rewards, rtol=0, atol=1e-12)
    if reward == "sparse":
        assert set(np.unique(batch)) <= {1.0, -0.02}
    # HER relabelling: the achieved goal as the desired one is a success at any precision.
    relabelled = env.compute_reward(np.stack(achieved), np.stack(achieved), np.array(infos))
    np.testing.assert_array_equal(relabelled, np.ones(60))


def test_compute_reward_shapes_and_epsilon_override() -> None:
    env = PcclReachEnv()
    env.reset(seed=0)
    goals = np.stack([env.reset()[0]["desired_goal"] for _ in range(12)]).reshape(4, 3, -1)
    shifted = goals.copy()
    shifted[..., 0] += 0.03  # 3 cm off in x, same orientation
    assert env.compute_reward(shifted, goals, None).shape == (4, 3)
    assert env.compute_terminated(shifted, goals, {}).shape == (4, 3)
    assert env.compute_truncated(shifted, goals, {}).shape == (4, 3)
    assert not env.compute_truncated(shifted, goals, {}).any()
    dense = env.compute_reward(shifted, goals, None)  # 3 cm <= epsilon 0.05: success
    np.testing.assert_array_equal(dense, np.ones((4, 3)))
    assert env.compute_reward(shifted[0, 0], goals[0, 0], {"epsilon": 0.01}) == \
        pytest.approx(-0.5 * 0.03, abs=1e-7)  # acos near 1 leaves ~1e-8 rad
    per_sample = np.array([[{"epsilon": e} for e in (0.01, 0.05, 0.01)]] * 4)
    out = env.compute_reward(shifted, goals, per_sample)
    np.testing.assert_allclose(out[:, 1], 1.0)
    np.testing.assert_allclose(out[:, [0, 2]], -0.015, atol=1e-7)


def _reachable_pose() -> tuple[np.ndarray, np.ndarray]:
    """A goal 0.2 / -0.1 rad of wrist_2 / wrist_3 from the start, and the action to it."""
    delta = np.array([0.0, 0.0, 0.0, 0.0, 0.2, -0.1])
    pose = UR5eKinematics().fk(PAPER_INITIAL_POSE + delta)
    return np.concatenate([pose.position, pose.quat_xyzw]), (delta / (math.pi / 6))


@pytest.mark.parametrize("as_goal", [False, True])
def test_a_success_terminates(as_goal: bool) -> None:
    env = PcclReachEnv(epsilon=0.01)
    pose7, action = _reachable_pose()
    goal = Goal(PAPER_INITIAL_POSE + 0, pose7[:3], pose7[3:]) if as_goal else pose7
    obs, info = env.reset(seed=0, options={"goal": goal})
    assert not info["is_success"]
    np.testing.assert_allclose(obs["desired_goal"], env.task.encode_pose(pose7))
    obs, r, terminated, truncated, info = env.step(action.astype(np.float32))
    assert terminated and not truncated
    assert r == 1.0 and info["is_success"]
    assert info["position_error"] < 1e-6 and info["orientation_error"] < 1e-6


def test_truncation_at_max_steps() -> None:
    env = PcclReachEnv(max_steps=3)
    env.reset(seed=1)
    flags = [env.step(np.zeros(6, np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="epsilon"):
        PcclReachEnv(epsilon=0.0)
    with pytest.raises(ValueError, match="reward"):
        PcclReachEnv(reward="shaped")
    with pytest.raises(ValueError, match="render_mode"):
        PcclReachEnv(render_mode="human")
    with pytest.raises(gymnasium.error.ResetNeeded):
        PcclReachEnv().step(np.zeros(6, np.float32))
    env = PcclReachEnv()
    with pytest.raises(ValueError, match="goal"):
        env.reset(options={"goal": [0.0, 0.0, 0.5]})


def test_from_config_follows_the_run() -> None:
    config = ExperimentConfig()
    config.task.encoding = "quat"
    config.task.reward = "sparse"
    env = PcclReachEnv.from_config(config)
    assert env.epsilon == config.final_precision
    assert env.observation_space["observation"].shape == (13,)
    assert env.task.config.reward == "sparse"


def test_goal_distance_step_scaling_env_passes_check_env_and_takes_smaller_steps() -> None:
    env = PcclReachEnv(step_scaling="goal_distance")
    checked(env, allowed=("not having a spec",))
    home, _ = env.reset(seed=3)
    near = env.task.decode_pose(home["achieved_goal"]) + np.array([0.04, 0, 0, 0, 0, 0, 0])
    obs, _ = env.reset(options={"goal": near})  # 4 cm away: a step of 1 is 0.06 rad
    start = obs["observation"][-6:].copy()
    tool7 = env.task.decode_pose(obs["achieved_goal"])
    goal7 = env.task.decode_pose(obs["desired_goal"])
    d_pos, d_orient = env.task.distances(tool7, goal7)
    expected = min(max(1.5 * (d_pos + d_orient), 1e-3), math.pi / 6)
    assert expected == pytest.approx(0.06, abs=1e-6)
    obs, *_ = env.step(np.full(6, 0.5))
    moved = np.abs(obs["observation"][-6:] - start)[[0, 1, 2, 4, 5]]  # wrist_1 is coupled
    np.testing.assert_allclose(moved, 0.5 * expected, rtol=1e-9)
    with pytest.raises(ValueError, match="step_scaling"):
        PcclReachEnv(step_scaling="bigger")
