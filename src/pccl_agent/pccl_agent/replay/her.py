"""Hindsight experience replay as a replay-buffer concern: relabel sampled transitions.

A relabelled transition keeps its state, action and next state, and takes as its goal a
pose the arm really reached later in the same episode; its reward and done flag are
recomputed with the task's vectorized ``compute_reward`` at the transition's own epsilon.
Nothing calls back into the arm, so this works the same behind ROS or in process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pccl_agent.replay.buffer import ReplayBuffer
from pccl_agent.task.reach import ReachTask

HER_STRATEGIES = ("none", "future", "final")
EPSILON_RELABELS = ("none", "tightest", "loguniform")


@dataclass
class ReplayConfig:
    """How sampled transitions are relabelled (the paper: not at all)."""

    her_strategy: str = "none"
    """'none' (the paper), 'future' (a pose reached at this step or later in the episode) or
    'final' (the episode's last pose)."""
    her_k: int = 4
    """Relabelled goals per real one: a sampled transition is relabelled with probability
    k / (k + 1) (0.8 for k = 4, as in the HER paper)."""
    epsilon_relabel: str = "none"
    """Relabel the precision of sampled transitions too (after any goal relabelling), with
    reward and done recomputed: 'tightest' gives a transition the smallest epsilon its
    achieved pose satisfies, max(d_pos, d_orient) (floored at epsilon_min), when that is at
    most epsilon_max, so the UVFA sees successes at every precision down to the floor;
    'loguniform' draws epsilon log-uniformly in [epsilon_min, epsilon_max]. 'none': the
    epsilon the transition was collected with (the paper)."""
    epsilon_relabel_prob: float = 0.5
    """Share of sampled transitions whose epsilon is relabelled."""
    epsilon_min: float = 0.005
    """Smallest epsilon relabelling gives (m and rad)."""
    epsilon_max: float = 0.25
    """Largest epsilon relabelling gives: the sparse curriculum's start."""

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        if self.her_strategy not in HER_STRATEGIES:
            raise ValueError(f"her_strategy must be one of {HER_STRATEGIES}, "
                             f"got '{self.her_strategy}'")
        if self.her_k < 1:
            raise ValueError(f"her_k must be >= 1, got {self.her_k}")
        if self.epsilon_relabel not in EPSILON_RELABELS:
            raise ValueError(f"epsilon_relabel must be one of {EPSILON_RELABELS}, "
                             f"got '{self.epsilon_relabel}'")
        if not (0.0 <= self.epsilon_relabel_prob <= 1.0):
            raise ValueError(f"epsilon_relabel_prob must be in [0, 1], got "
                             f"{self.epsilon_relabel_prob}")
        if not (0.0 < self.epsilon_min < self.epsilon_max < float("inf")):
            raise ValueError(f"need 0 < epsilon_min < epsilon_max, got {self.epsilon_min}, "
                             f"{self.epsilon_max}")

    @property
    def relabel_probability(self) -> float:
        return 0.0 if self.her_strategy == "none" else self.her_k / (self.her_k + 1)


def relabel(batch: dict[str, np.ndarray], idx: np.ndarray, buffer: ReplayBuffer,
            task: ReachTask, config: ReplayConfig, rng: np.random.Generator
            ) -> dict[str, np.ndarray]:
    """Relabel a sampled ``batch`` (rows ``idx`` of ``buffer``) in place and return it.

    Needs the per-transition fields ``t`` (step in its episode) and ``T`` (episode length).
    Episodes are stored contiguously (one ``add_batch`` each), so the transition ``o`` steps
    later sits at ``(idx + o) % capacity``; it is newer than ``idx``, so ring overwriting
    (oldest first) cannot have replaced it while ``idx`` itself is still there.
    """
    n = len(idx)
    chosen = rng.random(n) < config.relabel_probability
    draws = rng.random(n)  # drawn for every row: the stream does not depend on the mask
    if not chosen.any():
        return batch
    t = batch["t"][chosen].astype(np.int64)
    length = batch["T"][chosen].astype(np.int64)
    if config.her_strategy == "future":
        offset = (draws[chosen] * (length - t)).astype(np.int64)  # in [0, T - 1 - t]
    else:  # final
        offset = length - 1 - t
    future = (idx[chosen] + offset) % buffer.capacity
    desired7 = buffer.get(future)["achieved_next"].astype(np.float64)
    achieved7 = batch["achieved_next"][chosen].astype(np.float64)
    reward, success = task.compute_reward(achieved7, desired7, batch["epsilon"][chosen])
    batch["goal"][chosen] = task.encode_pose(desired7)
    batch["desired"][chosen] = desired7
    batch["reward"][chosen] = reward
    batch["done"][chosen] = success
    return batch


def relabel_epsilon(batch: dict[str, np.ndarray], task: ReachTask, config: ReplayConfig,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Give a share of the sampled transitions a new epsilon, in place; return the batch.

    The goal stays (real or hindsight); reward and done are recomputed for the new epsilon
    with the task's vectorized ``compute_reward``, so every stored fact stays consistent.
    """
    if config.epsilon_relabel == "none":
        return batch
    n = len(batch["epsilon"])
    chosen = rng.random(n) < config.epsilon_relabel_prob
    draws = rng.random(n)  # drawn for every row: the stream does not depend on the mask
    achieved7 = batch["achieved_next"][chosen].astype(np.float64)
    desired7 = batch["desired"][chosen].astype(np.float64)
    if config.epsilon_relabel == "tightest":
        d_pos, d_orient = task.distances(achieved7, desired7)
        tightest = np.maximum(np.maximum(d_pos, d_orient), config.epsilon_min)
        new_eps = np.where(tightest <= config.epsilon_max, tightest, batch["epsilon"][chosen])
    else:
        lo, hi = np.log(config.epsilon_min), np.log(config.epsilon_max)
        new_eps = np.exp(lo + draws[chosen] * (hi - lo))
    reward, success = task.compute_reward(achieved7, desired7, new_eps)
    batch["epsilon"][chosen] = new_eps
    batch["reward"][chosen] = reward
    batch["done"][chosen] = success
    return batch
