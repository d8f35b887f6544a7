"""Hindsight relabelling: goals come from the same episode's later poses, rewards recomputed."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.replay.buffer import ReplayBuffer
from pccl_agent.replay.her import ReplayConfig, relabel
from pccl_agent.task.reach import ReachTask, TaskConfig
from pccl_agent.training.rollout import replay_fields

ALWAYS = 10**12  # her_k so large that every sampled transition is relabelled


def fill(buffer: ReplayBuffer, task: ReachTask, lengths: list[int]) -> list[np.ndarray]:
    """Episodes whose achieved poses encode (episode, step) in x and y; returns their ids."""
    placed = []
    for e, n in enumerate(lengths):
        achieved = np.zeros((n, 7))
        achieved[:, 0] = e
        achieved[:, 1] = np.arange(n) * 0.01
        achieved[:, 6] = 1.0
        desired = np.tile([5.0, 5.0, 5.0, 0.0, 0.0, 0.0, 1.0], (n, 1))
        start = buffer.ptr
        buffer.add_batch(
            state=np.zeros((n, task.state_dim)), next_state=np.zeros((n, task.state_dim)),
            goal=np.tile(task.encode_pose(desired[0]), (n, 1)), epsilon=np.full(n, 0.05),
            action=np.zeros((n, 6)), reward=np.full(n, -1.0), done=np.zeros(n),
            achieved_next=achieved, desired=desired, t=np.arange(n), T=np.full(n, n))
        placed.append((start + np.arange(n)) % buffer.capacity)
    return placed


def make(capacity: int, lengths: list[int]) -> tuple[ReplayBuffer, ReachTask, list]:
    task = ReachTask(TaskConfig())
    fields = {**replay_fields(task), "t": (), "T": ()}
    buffer = ReplayBuffer(capacity, fields, seed=0)
    return buffer, task, fill(buffer, task, lengths)


@pytest.mark.parametrize("strategy", ["future", "final"])
def test_relabelled_goals_are_later_poses_of_the_same_episode(strategy: str) -> None:
    buffer, task, _ = make(100, [5, 7, 3])
    rng = np.random.default_rng(0)
    idx = buffer.sample_indices(500)
    batch = relabel(buffer.get(idx), idx, buffer, task,
                    ReplayConfig(her_strategy=strategy, her_k=ALWAYS), rng)
    own = batch["achieved_next"]
    new = batch["desired"]
    assert np.all(new[:, 0] == own[:, 0])  # same episode
    later = new[:, 1] >= own[:, 1] - 1e-6
    assert np.all(later)
    if strategy == "final":
        np.testing.assert_allclose(new[:, 1], (batch["T"] - 1) * 0.01, atol=1e-6)
    else:
        assert len(np.unique(np.round(new[:, 1] - own[:, 1], 4))) > 2  # several offsets
    reward, success = task.compute_reward(own.astype(float), new.astype(float),
                                          batch["epsilon"])
    np.testing.assert_allclose(batch["reward"], reward, atol=1e-6)
    np.testing.assert_array_equal(batch["done"], success.astype(np.float32))
    np.testing.assert_allclose(batch["goal"], task.encode_pose(new.astype(float)), atol=1e-6)
    assert success.any() and not success.all()  # offset 0 always succeeds; far ones not


def test_episodes_wrapping_the_ring_are_followed_across_the_end() -> None:
    buffer, task, placed = make(10, [4, 4, 4])  # the third episode wraps to slots 8, 9, 0, 1
    assert list(placed[2]) == [8, 9, 0, 1]
    idx = np.array([8, 8, 8, 8, 9, 9])
    batch = relabel(buffer.get(idx), idx, buffer, task,
                    ReplayConfig(her_strategy="final", her_k=ALWAYS), np.random.default_rng(1))
    assert np.all(batch["desired"][:, 0] == 2)
    np.testing.assert_allclose(batch["desired"][:, 1], 0.03, atol=1e-6)


def test_no_relabelling_keeps_the_batch() -> None:
    buffer, task, _ = make(50, [6, 6])
    idx = buffer.sample_indices(64)
    original = buffer.get(idx)
    out = relabel(buffer.get(idx), idx, buffer, task, ReplayConfig(her_strategy="none"),
                  np.random.default_rng(0))
    for key, value in original.items():
        np.testing.assert_array_equal(out[key], value)


def test_relabel_probability_is_k_over_k_plus_one() -> None:
    buffer, task, _ = make(200, [20] * 5)
    idx = buffer.sample_indices(20_000)
    batch = relabel(buffer.get(idx), idx, buffer, task,
                    ReplayConfig(her_strategy="future", her_k=4), np.random.default_rng(2))
    relabelled = np.mean(batch["desired"][:, 0] != 5.0)
    assert relabelled == pytest.approx(0.8, abs=0.02)


def test_invalid_replay_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="her_strategy"):
        ReplayConfig(her_strategy="episode").validate()
    with pytest.raises(ValueError, match="her_k"):
        ReplayConfig(her_k=0).validate()


# -- epsilon relabelling -------------------------------------------------------------------
def near_miss_batch(n: int, rng: np.random.Generator) -> tuple[dict, ReachTask]:
    """Transitions whose achieved pose is 0-40 cm / 0-0.4 rad from the goal, at eps 0.05."""
    from pccl_agent.task.rotations import rpy_to_quat

    task = ReachTask(TaskConfig())
    desired = np.tile([0.4, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0], (n, 1))
    achieved = desired.copy()
    achieved[:, :3] += rng.normal(size=(n, 3)) * rng.uniform(0, 0.4, (n, 1)) / np.sqrt(3)
    achieved[:, 3:] = rpy_to_quat(rng.uniform(-0.1, 0.1, (n, 3)))
    eps = np.full(n, 0.05, dtype=np.float32)
    reward, success = task.compute_reward(achieved, desired, eps)
    batch = {"achieved_next": achieved.astype(np.float32), "desired": desired.astype(np.float32),
             "epsilon": eps, "reward": reward.astype(np.float32),
             "done": success.astype(np.float32)}
    return batch, task


def test_tightest_epsilon_makes_near_poses_successes_at_their_own_precision() -> None:
    from pccl_agent.replay.her import relabel_epsilon

    rng = np.random.default_rng(1)
    batch, task = near_miss_batch(2000, rng)
    before = {k: v.copy() for k, v in batch.items()}
    config = ReplayConfig(epsilon_relabel="tightest", epsilon_relabel_prob=0.5,
                          epsilon_min=0.01, epsilon_max=0.2)
    relabel_epsilon(batch, task, config, np.random.default_rng(2))
    d_pos, d_orient = task.distances(before["achieved_next"].astype(float),
                                     before["desired"].astype(float))
    tightest = np.maximum(np.maximum(d_pos, d_orient), 0.01)
    changed = batch["epsilon"] != before["epsilon"]
    within = tightest <= 0.2
    assert 0.2 < within.mean() < 0.9
    assert abs(changed.mean() - 0.5 * within.mean()) < 0.05  # half chosen; near ones change
    np.testing.assert_allclose(batch["epsilon"][changed], tightest[changed], rtol=1e-6)
    assert np.all(tightest[changed] <= 0.2)
    assert np.all(batch["reward"][changed] == 1.0) and np.all(batch["done"][changed] == 1.0)
    unchanged = ~changed
    np.testing.assert_allclose(batch["reward"][unchanged], before["reward"][unchanged], atol=1e-6)
    assert (tightest[unchanged] > 0.2).any()  # far poses keep their epsilon and reward


def test_loguniform_epsilon_recomputes_reward_and_done() -> None:
    from pccl_agent.replay.her import relabel_epsilon

    rng = np.random.default_rng(3)
    batch, task = near_miss_batch(4000, rng)
    before_eps = batch["epsilon"].copy()
    config = ReplayConfig(epsilon_relabel="loguniform", epsilon_relabel_prob=1.0,
                          epsilon_min=0.005, epsilon_max=0.25)
    relabel_epsilon(batch, task, config, np.random.default_rng(4))
    eps = batch["epsilon"].astype(float)
    assert np.all((eps >= 0.005 * (1 - 1e-6)) & (eps <= 0.25 * (1 + 1e-6)))
    assert not np.array_equal(eps, before_eps)
    assert np.median(eps) == pytest.approx(np.sqrt(0.005 * 0.25), rel=0.1)  # log-uniform
    reward, success = task.compute_reward(batch["achieved_next"].astype(float),
                                          batch["desired"].astype(float), eps)
    np.testing.assert_allclose(batch["reward"], reward, atol=1e-6)
    np.testing.assert_array_equal(batch["done"], success)
    assert 0.05 < success.mean() < 0.95  # both outcomes occur


def test_no_epsilon_relabelling_leaves_the_batch_alone() -> None:
    from pccl_agent.replay.her import relabel_epsilon

    batch, task = near_miss_batch(100, np.random.default_rng(5))
    before = {k: v.copy() for k, v in batch.items()}
    for config in (ReplayConfig(), ReplayConfig(epsilon_relabel="tightest",
                                                epsilon_relabel_prob=0.0)):
        relabel_epsilon(batch, task, config, np.random.default_rng(6))
        for k in before:
            np.testing.assert_array_equal(batch[k], before[k])


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"epsilon_relabel": "always"}, "epsilon_relabel"),
    ({"epsilon_relabel_prob": 1.5}, "epsilon_relabel_prob"),
    ({"epsilon_min": 0.0}, "epsilon_min"),
    ({"epsilon_min": 0.3, "epsilon_max": 0.2}, "epsilon_min"),
])
def test_invalid_epsilon_relabel_config_names_the_field(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        ReplayConfig(**kwargs).validate()
