"""TrainedPolicy and its files: which file a folder means, what a loaded policy does, the
refusals of a checkpoint that is no usable policy, and export_policy's acting half.

The checkpoint is an untrained agent saved as training saves one (``untrained_run``); the
e2e tests load trained ones (tests/e2e/test_evaluate.py: corrupt files, another task)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pccl_agent.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from pccl_agent.training.policy import (
    CHECKPOINT_NAME,
    CONFIG_NAME,
    POLICY_KIND,
    POLICY_NAME,
    PolicyError,
    export_policy,
    load_policy,
    load_run_config,
    resolve_checkpoint,
)
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import PAPER_INITIAL_POSE


@pytest.fixture
def run(untrained_run: Path, tmp_path: Path) -> Path:
    """A copy of the run folder this test may change."""
    return Path(shutil.copytree(untrained_run, tmp_path / "run"))


def test_a_folder_means_its_checkpoint_else_its_exported_policy(tmp_path: Path) -> None:
    assert resolve_checkpoint(tmp_path) == tmp_path / CHECKPOINT_NAME  # neither: the usual
    (tmp_path / POLICY_NAME).write_bytes(b"")
    assert resolve_checkpoint(tmp_path) == tmp_path / POLICY_NAME  # a run record
    (tmp_path / CHECKPOINT_NAME).write_bytes(b"")
    assert resolve_checkpoint(str(tmp_path)) == tmp_path / CHECKPOINT_NAME  # both: training's
    assert resolve_checkpoint(tmp_path / "x.pt") == tmp_path / "x.pt"  # a file: as it is


def test_a_folder_with_neither_file_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=f"neither {CHECKPOINT_NAME} .* nor {POLICY_NAME}"):
        load_policy(tmp_path)


def test_the_loaded_policy_is_the_runs_agent_acting_greedily(untrained_run: Path) -> None:
    policy = load_policy(untrained_run)
    assert policy.epoch == 3 and policy.checkpoint_path == untrained_run / CHECKPOINT_NAME
    assert policy.config.ddpg.hidden == (16, 16)
    assert policy.final_precision == policy.config.final_precision
    saved = load_checkpoint(untrained_run / CHECKPOINT_NAME)["agent"]["actor"]
    assert all(torch.equal(v, policy.agent.actor.state_dict()[k]) for k, v in saved.items())
    state = ArmState(np.array(PAPER_INITIAL_POSE), np.array([0.1, 0.2, 0.3]),
                     np.array([0.0, 0.0, 0.0, 1.0]), 1)
    desired7 = np.array([0.3, -0.2, 0.4, 1.0, 0.0, 0.0, 0.0])
    action = policy.act_on(state, desired7, 0.05)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    np.testing.assert_array_equal(action, policy.act(policy.task.state_vector(state),
                                                     policy.task.encode_pose(desired7), 0.05))
    np.testing.assert_array_equal(action, policy.act_on(state, desired7, 0.05))  # greedy
    assert not np.array_equal(action, policy.act_on(state, desired7, 0.5))  # eps is an input


def test_a_batch_of_states_gets_a_batch_of_actions(untrained_run: Path) -> None:
    policy = load_policy(untrained_run)
    rng = np.random.default_rng(0)
    states = rng.normal(size=(5, policy.task.state_dim))
    goals = rng.normal(size=(5, policy.task.goal_dim))
    actions = policy.act(states, goals, np.full(5, 0.05))
    assert actions.shape == (5, 6)
    np.testing.assert_allclose(actions[2], policy.act(states[2], goals[2], 0.05), atol=1e-6)


def test_the_config_can_come_from_elsewhere(run: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "cfg.yaml"
    (run / CONFIG_NAME).rename(elsewhere)
    with pytest.raises(PolicyError, match=f"no {CONFIG_NAME} at"):
        load_policy(run)
    assert load_policy(run, config_path=elsewhere).epoch == 3


def test_a_bad_run_config_is_named_with_its_file(tmp_path: Path) -> None:
    path = tmp_path / CONFIG_NAME
    path.write_text("ddpg: {gamma: 2.0}\n")
    with pytest.raises(PolicyError, match=r"^unusable run config: ") as info:
        load_run_config(path)
    assert str(path) in str(info.value) and "gamma" in str(info.value)
    path.write_text("ddpg: {no_such_key: 1}\n")
    with pytest.raises(PolicyError, match="no_such_key"):
        load_run_config(path)


@pytest.mark.parametrize(("agent", "text"), [
    (None, "holds no agent state"),
    ([1, 2], "holds no agent state"),
    ({"act_dim": 6}, "no valid obs_dim/act_dim"),
    ({"obs_dim": "many", "act_dim": 6}, "no valid obs_dim/act_dim"),
])
def test_a_checkpoint_without_a_usable_agent_is_refused(run: Path, agent: object,
                                                        text: str) -> None:
    save_checkpoint(run / CHECKPOINT_NAME, {"epoch": 1, "agent": agent})
    with pytest.raises(PolicyError, match=text):
        load_policy(run)


def test_a_checkpoint_without_an_integer_epoch_is_epoch_0(run: Path) -> None:
    state = load_checkpoint(run / CHECKPOINT_NAME)
    for epoch in (None, "3", 2.5):
        save_checkpoint(run / CHECKPOINT_NAME, {**state, "epoch": epoch})
        assert load_policy(run).epoch == 0


def test_the_exported_policy_acts_exactly_like_the_checkpoint(run: Path, tmp_path: Path
                                                              ) -> None:
    record = tmp_path / "record"
    record.mkdir()
    written = export_policy(run, record)  # a folder: it gets policy.pt
    assert written == record / POLICY_NAME
    exported = load_checkpoint(written)
    assert exported["kind"] == POLICY_KIND and (exported["epoch"], exported["env_steps"]) == (
        3, 42)
    assert "critic" not in exported["agent"] and "actor" in exported["agent"]
    assert written.stat().st_size < (run / CHECKPOINT_NAME).stat().st_size
    shutil.copy(run / CONFIG_NAME, record / CONFIG_NAME)
    full, acting = load_policy(run), load_policy(record)  # the folder resolves to policy.pt
    assert acting.checkpoint_path == written and acting.epoch == 3
    obs = np.random.default_rng(1).normal(size=(8, full.task.obs_dim))
    np.testing.assert_array_equal(full.agent.act(obs), acting.agent.act(obs))


def test_an_export_to_a_file_path_writes_that_file(run: Path, tmp_path: Path) -> None:
    assert export_policy(run / CHECKPOINT_NAME, tmp_path / "p.pt") == tmp_path / "p.pt"
    assert load_checkpoint(tmp_path / "p.pt")["kind"] == POLICY_KIND


def test_an_export_of_another_epoch_than_evaluated_writes_nothing(run: Path,
                                                                  tmp_path: Path) -> None:
    with pytest.raises(PolicyError, match="is at env_steps 42, but the evaluations were of "
                                          "env_steps 40"):
        export_policy(run, tmp_path / "p.pt", {"epoch": 3, "env_steps": 40})
    assert not (tmp_path / "p.pt").exists()
    export_policy(run, tmp_path / "p.pt", {"epoch": 3, "env_steps": 42})
    assert (tmp_path / "p.pt").exists()


def test_an_export_needs_a_usable_config_beside_the_checkpoint(run: Path, tmp_path: Path
                                                               ) -> None:
    (run / CONFIG_NAME).unlink()
    with pytest.raises(PolicyError, match=f"no {CONFIG_NAME}"):
        export_policy(run, tmp_path / "p.pt")
    assert not (tmp_path / "p.pt").exists()
