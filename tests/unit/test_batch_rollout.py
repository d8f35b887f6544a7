"""run_episodes on k arms: the same episodes as k one-arm rollouts, and the trainer's batched
evaluation gives the one-arm evaluation's figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_agent.config import ExperimentConfig, apply_overrides, preset_overrides
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.batch_rollout import run_episodes
from pccl_agent.training.rollout import run_episode
from pccl_agent.training.trainer import ScheduleEpsilon, Trainer
from pccl_sim_bridge.arm_batch import InProcessArmBatch
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.sim_config import SimConfig


def _config(preset: str, num_arms: int = 1) -> ExperimentConfig:
    config = ExperimentConfig()
    if preset != "paper":
        apply_overrides(config, preset_overrides(preset))
    apply_overrides(config, {"train": {"transport": "inproc", "eval_goals": 6,
                                       "num_arms": num_arms, "buffer_size": 10_000}})
    return config.validate()


def _trainer(tmp_path: Path, config: ExperimentConfig, batch: bool) -> Trainer:
    sim = SimConfig(mode="kinematic", seed=config.train.seed)
    return Trainer(config, InProcessArm(sim), ScheduleEpsilon(config.curriculum), tmp_path,
                   arm_batch=InProcessArmBatch(sim, config.train.num_arms) if batch else None)


def test_action_to_increments_is_the_one_arm_rule_row_by_row() -> None:
    for preset in ("paper", "precise"):
        task = ReachTask(_config(preset).task)
        rng = np.random.default_rng(0)
        arm = InProcessArm(SimConfig(mode="kinematic"))
        state = arm.reset()
        joints = np.tile(state.joint_positions, (5, 1)) + rng.normal(0, 0.3, (5, 6))
        tools = np.stack([np.concatenate([state.ee_position, state.ee_quat_xyzw])] * 5)
        goals = tools + np.concatenate([rng.normal(0, 0.1, (5, 3)), np.zeros((5, 4))], 1)
        actions = rng.uniform(-1.5, 1.5, (5, 6))
        batched = task.action_to_increments(actions, joints, tools, goals)
        for i in range(5):
            np.testing.assert_allclose(
                batched[i], task.action_to_increment(actions[i], joints[i], tools[i],
                                                     goals[i]), atol=1e-14)


@pytest.mark.parametrize("preset", ["paper", "precise"])
def test_greedy_episodes_on_k_arms_equal_k_one_arm_episodes(tmp_path: Path,
                                                            preset: str) -> None:
    config = _config(preset, num_arms=4)
    trainer = _trainer(tmp_path, config, batch=True)
    goals = trainer.eval_goals[:4]
    epsilon = 0.3  # loose enough that some untrained episodes succeed early and drop out
    batched = run_episodes(trainer.task, trainer.agent, trainer.arm_batch, goals, epsilon,
                           explore=False, rng=None, collect=True)
    for goal, got in zip(goals, batched, strict=True):
        want = run_episode(trainer.task, trainer.agent, trainer.arm, goal, epsilon,
                           explore=False, rng=None, collect=True)
        assert (got.success, got.steps) == (want.success, want.steps)
        # float32 actor: a batched forward pass rounds differently from k single ones
        assert got.final_pos_err == pytest.approx(want.final_pos_err, abs=1e-6)
        for name, rows in want.transitions.items():
            np.testing.assert_allclose(got.transitions[name], rows, atol=1e-5, err_msg=name)


def test_batched_evaluation_gives_the_one_arm_figures(tmp_path: Path) -> None:
    one = _trainer(tmp_path / "one", _config("precise"), batch=False).evaluate(0.2)
    many = _trainer(tmp_path / "many", _config("precise", num_arms=4), batch=True)
    assert many.evaluate(0.2) == pytest.approx(one, abs=1e-6)


def test_more_goals_than_arms_is_refused(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, _config("paper", num_arms=2), batch=True)
    with pytest.raises(ValueError, match=r"1\.\.2 goals"):
        run_episodes(trainer.task, trainer.agent, trainer.arm_batch, trainer.eval_goals[:3],
                     0.1, explore=False, rng=None, collect=False)


def test_a_seeded_run_on_n_arms_is_deterministic(tmp_path: Path) -> None:
    rows = []
    for name in ("a", "b"):
        config = _config("precise", num_arms=3)
        config.train.episodes_per_epoch = 4  # a last chunk of one arm: uneven batches too
        config.ddpg.updates_per_epoch = 4
        trainer = _trainer(tmp_path / name, config, batch=True)
        rows.append([trainer.train_epoch(epoch) for epoch in range(2)])
    strip = [[{k: v for k, v in row.items() if k != "wall_s"} for row in run] for run in rows]
    assert strip[0] == strip[1]
    assert strip[0][1]["env_steps"] > strip[0][0]["env_steps"] > 0


def _noisy_run(tmp_path: Path, noise: float, true_pose: bool, batch: bool):
    config = _config("paper", num_arms=3)
    sim = SimConfig(mode="kinematic", seed=0, position_noise_std=noise)
    trainer = Trainer(config, InProcessArm(sim), ScheduleEpsilon(config.curriculum), tmp_path,
                      arm_batch=InProcessArmBatch(sim, 3))
    goals = trainer.eval_goals[:3]
    rng = np.random.default_rng(1)
    if batch:
        return trainer.task, run_episodes(trainer.task, trainer.agent, trainer.arm_batch,
                                          goals, 0.3, explore=True, rng=rng, collect=True,
                                          reward_on_true_pose=true_pose)
    judge = trainer.arm.true_tool_pose7 if true_pose else None
    return trainer.task, [run_episode(trainer.task, trainer.agent, trainer.arm, g, 0.3,
                                      explore=True, rng=rng, collect=True, true_pose=judge)
                          for g in goals]


@pytest.mark.parametrize("batch", [True, False])
def test_rewards_on_the_true_pose_judge_the_truth_and_stop_on_the_reading(
        tmp_path: Path, batch: bool) -> None:
    """With noisy readings, rewards, done and achieved_next are the true pose's, while an
    episode still ends at its first reading within epsilon (as a real arm's would)."""
    task, results = _noisy_run(tmp_path, noise=0.02, true_pose=True, batch=batch)
    for r in results:
        t = r.transitions
        reward, done = task.compute_reward(t["achieved_next"], t["desired"], 0.3)
        np.testing.assert_allclose(t["reward"], reward)
        np.testing.assert_array_equal(t["done"], done.astype(float))
        readings = task.decode_pose(t["next_state"][:, :task.goal_dim])
        assert np.abs(readings[:, :3] - t["achieved_next"][:, :3]).max() > 1e-3  # noise
        _, read_success = task.compute_reward(readings, t["desired"], 0.3)
        assert not read_success[:-1].any()  # the reading decides when the reach stops
        assert read_success[-1] or r.steps == task.config.max_steps
        assert r.success == bool(done[-1])
    assert len(results) == 3


@pytest.mark.parametrize("batch", [True, False])
def test_without_sensor_noise_rewards_on_the_true_pose_change_nothing(tmp_path: Path,
                                                                      batch: bool) -> None:
    _, plain = _noisy_run(tmp_path / "a", noise=0.0, true_pose=False, batch=batch)
    _, judged = _noisy_run(tmp_path / "b", noise=0.0, true_pose=True, batch=batch)
    for a, b in zip(plain, judged, strict=True):
        assert (a.success, a.steps) == (b.success, b.steps)
        for name, rows in a.transitions.items():
            np.testing.assert_allclose(b.transitions[name], rows, atol=1e-12, err_msg=name)


def test_rewards_on_the_true_pose_need_the_inproc_transport() -> None:
    config = ExperimentConfig()
    apply_overrides(config, {"train": {"reward_on_true_pose": True}})
    with pytest.raises(Exception, match="reward_on_true_pose needs transport 'inproc'"):
        config.validate()


def test_batched_episodes_from_start_poses_equal_one_arm_episodes(tmp_path: Path) -> None:
    """Arms driven to their own start poses first (None: the initial pose) give the
    episodes one arm gives from the same starts; the moves are not transitions."""
    config = _config("precise", num_arms=3)
    trainer = _trainer(tmp_path, config, batch=True)
    goals = trainer.eval_goals[:3]
    starts = [trainer.start_sampler.sample().joint_positions, None,
              trainer.start_sampler.sample().joint_positions]
    batched = run_episodes(trainer.task, trainer.agent, trainer.arm_batch, goals, 0.3,
                           explore=False, rng=None, collect=True, start_joints=starts)
    for goal, start, got in zip(goals, starts, batched, strict=True):
        want = run_episode(trainer.task, trainer.agent, trainer.arm, goal, 0.3,
                           explore=False, rng=None, collect=True, start_joints=start)
        assert (got.success, got.steps) == (want.success, want.steps)
        for name, rows in want.transitions.items():
            np.testing.assert_allclose(got.transitions[name], rows, atol=1e-5, err_msg=name)
    first = batched[0].transitions["state"][0, trainer.task.goal_dim:]
    np.testing.assert_allclose(first, starts[0], atol=1e-9)  # it began where it was sent


def test_a_batched_trainer_takes_random_starts(tmp_path: Path) -> None:
    config = _config("precise", num_arms=5)
    config.train.random_start_fraction = 1.0
    trainer = _trainer(tmp_path, config.validate(), batch=True)
    results = list(trainer._training_episodes(0.3))
    begins = np.array([r.transitions["state"][0, trainer.task.goal_dim:] for r in results])
    assert len(np.unique(np.round(begins, 6), axis=0)) == len(results)  # none at home
