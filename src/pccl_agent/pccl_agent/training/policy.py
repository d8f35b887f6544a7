"""A trained policy loaded from a run folder: the run's config, its task and its actor.

Shared by ``evaluate``, ``serve`` and ``render`` (each steps it with
``rollout.reach_steps``); ROS-free and MuJoCo-free. The
checkpoint is read with ``torch.load(weights_only=True)`` (``checkpoint.load_checkpoint``),
so a crafted file is refused before any of its code can run, and the network is checked
against the task the run's ``config.yaml`` describes, so a policy is never fed inputs of
another encoding.

A run folder has the training checkpoint (``checkpoint.pt``, ~5 MB: everything needed to
resume). ``export_policy`` writes its acting half, ``policy.pt`` (~0.6 MB: actor and input
normalizer), which is what a committed run record keeps, so a fresh clone can evaluate,
render and serve every reported policy without its training machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pccl_agent.algos.ddpg import DDPG, POLICY_STATE_KEYS
from pccl_agent.algos.factory import make_agent
from pccl_agent.config import ConfigError, ExperimentConfig, apply_overrides, load_yaml
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from pccl_msgs_py.arm import ArmState

CHECKPOINT_NAME = "checkpoint.pt"
POLICY_NAME = "policy.pt"
CONFIG_NAME = "config.yaml"
POLICY_KIND = "policy-only"
"""``kind`` of an exported policy file: it can act, not resume training."""


class PolicyError(CheckpointError):
    """A checkpoint that loads but cannot be used as this run's policy: no or bad
    config.yaml beside it, no agent state in it, or a network that does not fit the task."""


def resolve_checkpoint(path: str | Path) -> Path:
    """``RUN_DIR`` -> ``RUN_DIR/checkpoint.pt``, or ``RUN_DIR/policy.pt`` where the folder
    has only the exported policy (a run record); a file path is returned as it is."""
    path = Path(path)
    if not path.is_dir():
        return path
    if not (path / CHECKPOINT_NAME).exists() and (path / POLICY_NAME).exists():
        return path / POLICY_NAME
    return path / CHECKPOINT_NAME


def _existing_checkpoint(path: str | Path) -> Path:
    """``resolve_checkpoint``, with a folder that has neither file refused by name."""
    ckpt = resolve_checkpoint(path)
    if Path(path).is_dir() and not ckpt.exists():
        raise CheckpointError(f"{path} has neither {CHECKPOINT_NAME} (a run folder) nor "
                              f"{POLICY_NAME} (a run record): no policy to load")
    return ckpt


@dataclass
class TrainedPolicy:
    """The greedy policy of a run, ready to act."""

    config: ExperimentConfig
    """The run's resolved config (its config.yaml over the defaults), validated."""
    task: ReachTask
    """The reach task of ``config.task``: encodings, rewards, increments."""
    agent: DDPG
    """The DDPG agent with the checkpoint's weights; its numpy policy is synced."""
    checkpoint_path: Path
    """The checkpoint file the weights came from."""
    epoch: int
    """Epochs trained when the checkpoint was written."""

    @property
    def final_precision(self) -> float:
        """The run's e_m."""
        return self.config.final_precision

    def act(self, state_vec: np.ndarray, goal_vec: np.ndarray,
            epsilon: float | np.ndarray) -> np.ndarray:
        """Greedy action(s) in [-1, 1] (..., 6) for state and goal vectors in the task's
        encoding (..., state_dim) and (..., goal_dim) at precision ``epsilon``."""
        return self.agent.act(self.task.observation(state_vec, goal_vec, epsilon),
                              explore=False)

    def act_on(self, state: ArmState, desired7: np.ndarray, epsilon: float) -> np.ndarray:
        """Greedy action (6,) for an arm state and a goal pose (7,) = position + quat xyzw."""
        return self.act(self.task.state_vector(state), self.task.encode_pose(desired7), epsilon)


def load_run_config(config_path: Path) -> ExperimentConfig:
    """The run config in ``config_path`` over the defaults, validated; PolicyError if not."""
    if not config_path.is_file():
        raise PolicyError(f"no {CONFIG_NAME} at {config_path}: the policy's task (encoding, "
                          "reward, goals) is unknown without the run's config")
    try:
        return apply_overrides(ExperimentConfig(), load_yaml(config_path)).validate()
    except ConfigError as exc:
        message = str(exc)  # it names the file where the key came from it
        if not message.startswith(str(config_path)):
            message = f"{config_path}: {message}"
        raise PolicyError(f"unusable run config: {message}") from exc


def _check_agent_state(agent_state: Any, task: ReachTask, where: Path) -> None:
    if not isinstance(agent_state, dict):
        raise PolicyError(f"{where} holds no agent state (not a training checkpoint)")
    try:
        dims = (int(agent_state["obs_dim"]), int(agent_state["act_dim"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyError(f"{where}: agent state has no valid obs_dim/act_dim") from exc
    if dims != (task.obs_dim, task.act_dim):
        raise PolicyError(
            f"{where}: the network takes obs_dim {dims[0]} / act_dim {dims[1]}, but the "
            f"config's task (encoding '{task.config.encoding}') needs obs_dim {task.obs_dim} "
            f"/ act_dim {task.act_dim}: this checkpoint belongs to another task config")


def load_policy(path: str | Path, config_path: str | Path | None = None) -> TrainedPolicy:
    """Load the policy of a run folder, a run record or a checkpoint or policy file.

    ``config_path`` defaults to ``config.yaml`` beside the checkpoint. Raises
    CheckpointError (missing, truncated, corrupt, unsafe or foreign file) or its subclass
    PolicyError (no usable config, no agent state, network and task disagree).
    """
    ckpt = _existing_checkpoint(path)
    cfg_path = Path(config_path) if config_path is not None else ckpt.parent / CONFIG_NAME
    state = load_checkpoint(ckpt)  # the weights_only load comes first: nothing runs before
    return _policy_from_state(state, ckpt, load_run_config(cfg_path))


def _policy_from_state(state: dict[str, Any], ckpt: Path,
                       config: ExperimentConfig) -> TrainedPolicy:
    task = ReachTask(config.task)
    agent_state = state.get("agent")
    _check_agent_state(agent_state, task, ckpt)
    try:
        agent = make_agent(task.obs_dim, task.act_dim, config.ddpg)
        agent.load_policy_state(agent_state)
    except (KeyError, TypeError, ValueError) as exc:  # the agent's own checks: one line
        raise PolicyError(f"{ckpt}: the network does not fit the run's config (another "
                          f"architecture?): {' '.join(str(exc).split())}") from exc
    except RuntimeError as exc:  # torch's shape mismatch: pages of text, not passed on
        raise PolicyError(f"{ckpt}: the network's tensor shapes differ from those the run's "
                          "config builds (another architecture's checkpoint)") from exc
    epoch = state.get("epoch", 0)
    return TrainedPolicy(config, task, agent, ckpt,
                         int(epoch) if isinstance(epoch, int) else 0)


def export_policy(checkpoint: str | Path, out: str | Path,
                  expected: dict[str, int] | None = None) -> Path:
    """Write the acting half of a training checkpoint (a run folder or a file) to ``out``
    (a file, or a folder that gets ``policy.pt``), atomically; returns the file written.

    The checkpoint must make a usable policy with the config beside it (as ``load_policy``
    checks), and where ``expected`` names values (``epoch``, ``env_steps``) the checkpoint's
    must equal them: a run record's policy must be the one its evaluations measured, not a
    later checkpoint of a run resumed for more epochs. Otherwise CheckpointError (or
    PolicyError) says why, and nothing is written. The agent state is copied as the
    checkpoint has it (its seed and config included), less the critic and optimizers.
    """
    ckpt = _existing_checkpoint(checkpoint)
    state = load_checkpoint(ckpt)
    _policy_from_state(state, ckpt, load_run_config(ckpt.parent / CONFIG_NAME))
    for key, value in (expected or {}).items():
        if state.get(key) != value:
            raise PolicyError(f"{ckpt} is at {key} {state.get(key)}, but the evaluations "
                              f"were of {key} {value}: it is not the evaluated policy")
    target = Path(out)
    target = target / POLICY_NAME if target.is_dir() else target
    save_checkpoint(target, {
        "kind": POLICY_KIND,
        "epoch": state.get("epoch"),
        "env_steps": state.get("env_steps"),
        # (checkpoints older than the agent's seed field have no "seed": kept as they are)
        "agent": {k: state["agent"][k] for k in POLICY_STATE_KEYS if k in state["agent"]},
    })
    return target
