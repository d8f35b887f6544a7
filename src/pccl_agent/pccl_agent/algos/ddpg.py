"""DDPG (+ UVFA inputs) with a fast CPU update and numpy policy inference, ROS-free.

The update math is the textbook one (Lillicrap et al.; CleanRL ``ddpg_continuous_action``)::

    y            = r + gamma * (1 - done) * Q'(s', pi'(s'))      # no grad
    critic_loss  = mean((Q(s, a) - y)^2)                         # critic Adam step
    actor_loss   = -mean(Q(s, pi(s)))                            # actor Adam step (new Q)
    theta'       = tau * theta + (1 - tau) * theta'              # both targets

Only *how* it is computed is tuned for a 2-core CPU (all measured, see
``benchmarks/bench_ddpg_update.py``): fused Adam, ``torch._foreach_lerp_`` soft updates,
the actor's backward restricted to the actor's parameters (the critic's weight gradients
from the actor loss are never used, so they are not computed), grads set to None, and
losses kept as tensors until the end of ``train()``; ~0.8x the time of the naive eager loop.
A test checks the parameters against a plain reference implementation. ``torch.compile`` of
the two loss functions works offline here (~30 s first compile, ~3 s from the cache) but
gained ~1%, so it is left out. ``torch_threads`` defaults to 1: with two threads on two
busy cores an update took 20x longer. It caps numpy's BLAS pool too (``act`` is numpy
matmuls): OpenBLAS's default of one thread per core made a ten-row forward pass take 0.3-5
ms instead of ~60 us whenever another process kept a core busy.

Acting never touches torch: ``act`` runs a float32 numpy copy of the actor (refreshed by
``sync_policy()``, automatically before the first ``act`` after any update), ~4x faster
than a torch forward for one observation.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import threadpoolctl
import torch
from torch import nn

from pccl_agent.algos.networks import Actor, Critic
from pccl_agent.algos.normalizer import RunningNormalizer

logger = logging.getLogger(__name__)

BATCH_KEYS = ("obs", "action", "reward", "next_obs", "done")
STAT_KEYS = ("critic_loss", "actor_loss", "q_mean")
ALGORITHMS = ("ddpg", "td3", "sac")
POLICY_STATE_KEYS = ("obs_dim", "act_dim", "seed", "config", "actor", "normalizer")
"""What a policy-only state (``DDPG.policy_state_dict``) keeps of the agent's state."""


def limit_threads(threads: int) -> None:
    """Cap torch's intra-op threads and numpy's BLAS pool (both process-wide) at ``threads``.

    Both matter beside other work: a BLAS or torch worker spinning for a core that another
    process holds turns microsecond calls into milliseconds (benchmarks.md, DDPG update and
    training end to end)."""
    torch.set_num_threads(threads)
    threadpoolctl.threadpool_limits(limits=threads, user_api="blas")


@dataclass
class DDPGConfig:
    """DDPG hyper-parameters; defaults are the paper's Table I."""

    gamma: float = 0.98
    """Discount factor."""
    tau: float = 0.01
    """Soft target update rate: theta' <- tau * theta + (1 - tau) * theta'."""
    actor_lr: float = 1e-4
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic."""
    hidden: tuple[int, ...] = (512, 256, 64)
    """Hidden layer sizes (ReLU) of both actor and critic."""
    batch_size: int = 128
    """Transitions per update."""
    action_noise: float = 0.1
    """Std of the Gaussian noise added to the policy's action when exploring."""
    random_action_prob: float = 0.3
    """Probability of a uniform random action in [-1, 1] when exploring ("epsilon-greedy"
    in Table I; 0.3 as in the OpenAI HER baselines)."""
    updates_per_epoch: int = 64
    """Gradient updates per epoch (read by the trainer)."""
    normalize_inputs: bool = False
    """Normalize observations with running mean/std (off in the paper's setup)."""
    norm_clip: float = 5.0
    """Clip of normalized observations (only with normalize_inputs)."""
    norm_eps: float = 1e-2
    """Floor on the normalizer's std (only with normalize_inputs)."""
    torch_threads: int = 1
    """Threads of torch (the updates) and of numpy's BLAS (``act``), set at construction
    for the whole process (0: leave both alone). Use 1 when several runs share the cores."""
    algorithm: str = "ddpg"
    """'ddpg' (the paper), 'td3' (Fujimoto et al. 2018: DDPG plus clipped double Q, target
    policy smoothing and delayed actor updates; ``pccl_agent.algos.td3``) or 'sac' (soft
    actor-critic with a learned temperature; ``pccl_agent.algos.sac``; explores by sampling its
    own policy, so action_noise and random_action_prob are unused)."""
    target_noise: float = 0.2
    """TD3: std of the Gaussian noise on the target policy's action."""
    target_noise_clip: float = 0.5
    """TD3: the target noise is clipped to +- this."""
    policy_delay: int = 2
    """TD3: critic updates per actor (and target) update."""
    sac_init_alpha: float = 0.1
    """SAC: initial temperature (learned from there towards entropy -act_dim)."""
    clip_target_q: bool = False
    """Clip the target critic's value Q'(s', a') in the TD target to at most target_q_max
    (DDPG and TD3; off in the paper). In the reach task success pays 1 and ends the
    episode and every other reward is <= 0, so no return exceeds 1: a target above it is
    pure overestimation, which the bootstrap then feeds back. Measured: the one precise
    sparse grid run whose batch-mean Q passed 1 (seed 4, PCCL) collapsed from 0.89 to 0.09
    evaluation success within 50 epochs (docs/benchmarks.md)."""
    target_q_max: float = 1.0
    """Upper bound of Q'(s', a') with clip_target_q: the task's largest return (its success
    reward)."""

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        checks: list[tuple[str, bool, str]] = [
            ("gamma", 0.0 < self.gamma <= 1.0, "must be in (0, 1]"),  # 0: no future at all
            ("tau", 0.0 < self.tau <= 1.0, "must be in (0, 1]"),
            ("actor_lr", self.actor_lr > 0.0, "must be > 0"),
            ("critic_lr", self.critic_lr > 0.0, "must be > 0"),
            (
                "hidden",
                len(self.hidden) > 0
                and all(isinstance(h, int | np.integer) and h > 0 for h in self.hidden),
                "must be a non-empty sequence of positive ints",
            ),
            ("batch_size", self.batch_size >= 1, "must be >= 1"),
            ("action_noise", self.action_noise >= 0.0, "must be >= 0"),
            ("random_action_prob", 0.0 <= self.random_action_prob <= 1.0, "must be in [0, 1]"),
            ("updates_per_epoch", self.updates_per_epoch >= 0, "must be >= 0"),
            ("normalize_inputs", isinstance(self.normalize_inputs, bool), "must be a bool"),
            ("norm_clip", self.norm_clip > 0.0, "must be > 0"),
            ("norm_eps", self.norm_eps > 0.0, "must be > 0"),
            ("torch_threads", self.torch_threads >= 0, "must be >= 0"),
            ("algorithm", self.algorithm in ALGORITHMS, f"must be one of {ALGORITHMS}"),
            ("target_noise", self.target_noise >= 0.0, "must be >= 0"),
            ("target_noise_clip", self.target_noise_clip >= 0.0, "must be >= 0"),
            ("policy_delay", self.policy_delay >= 1, "must be >= 1"),
            ("sac_init_alpha", self.sac_init_alpha > 0.0, "must be > 0"),
            ("clip_target_q", isinstance(self.clip_target_q, bool), "must be a bool"),
            ("target_q_max", True, "must be a finite number"),
            ("clip_target_q", not (self.clip_target_q and self.algorithm == "sac"),
             "is for ddpg and td3 (SAC's soft target adds an entropy bonus that has no such "
             "bound; train --preset precise sets it for sparse reward: add --set "
             "ddpg.clip_target_q=false)"),
        ]
        for name, ok, why in checks:
            value = getattr(self, name)
            if isinstance(value, float) and not math.isfinite(value):
                ok = False
            if not ok:
                raise ValueError(f"DDPGConfig.{name} {why}, got {value!r}")


def _as_tensor(x: np.ndarray | torch.Tensor) -> torch.Tensor:
    """float32 CPU tensor view of x (no copy for float32 numpy arrays)."""
    if isinstance(x, torch.Tensor):
        return x.to(dtype=torch.float32)
    x = np.asarray(x)
    if x.dtype != np.float32:
        x = x.astype(np.float32)
    return torch.from_numpy(x)


class DDPG:
    """DDPG agent: actor, critic, their targets and Adam optimizers.

    Args:
        obs_dim: size of the (UVFA) input, e.g. state + goal + epsilon.
        act_dim: size of the action.
        config: hyper-parameters (validated here).
        seed: seeds the weight initialization (the global torch RNG is left untouched).
    """

    def __init__(
        self, obs_dim: int, act_dim: int, config: DDPGConfig | None = None, seed: int = 0
    ) -> None:
        self.config = config = copy.deepcopy(config) if config is not None else DDPGConfig()
        config.validate()
        if obs_dim <= 0 or act_dim <= 0:
            raise ValueError(f"obs_dim and act_dim must be positive, got {obs_dim}, {act_dim}")
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.seed = int(seed)
        if config.torch_threads > 0:
            limit_threads(config.torch_threads)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.actor = Actor(self.obs_dim, self.act_dim, config.hidden)
            self.critic = Critic(self.obs_dim, self.act_dim, config.hidden)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # fused Adam is ~2.3x faster than the default/foreach kernels here, same math.
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), config.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), config.critic_lr, fused=True)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._actor_target_params = list(self.actor_target.parameters())
        self._critic_target_params = list(self.critic_target.parameters())

        self.normalizer: RunningNormalizer | None = (
            RunningNormalizer(self.obs_dim, config.norm_clip, config.norm_eps)
            if config.normalize_inputs
            else None
        )
        self.n_updates = 0
        self._np_layers: list[tuple[np.ndarray, np.ndarray]] = []
        self.sync_policy()

    # ------------------------------------------------------------------ acting
    def sync_policy(self) -> None:
        """Refresh the float32 numpy copy of the actor used by ``act``."""
        with torch.no_grad():
            self._np_layers = [
                (
                    np.ascontiguousarray(lin.weight.detach().numpy().T, dtype=np.float32),
                    lin.bias.detach().numpy().astype(np.float32, copy=True),
                )
                for lin in self.actor.linear_layers()
            ]
        self._policy_stale = False

    def _policy_linear(self, x: np.ndarray) -> np.ndarray:
        """The actor's network before its output squashing, as numpy matmuls."""
        if self._policy_stale:
            self.sync_policy()
        *hidden, (w_out, b_out) = self._np_layers
        for w, b in hidden:
            x = x @ w
            x += b
            np.maximum(x, 0.0, out=x)
        x = x @ w_out
        x += b_out
        return x

    def _policy_numpy(self, x: np.ndarray) -> np.ndarray:
        """The actor as numpy matmuls: x (..., obs_dim) float32 -> (..., act_dim)."""
        x = self._policy_linear(x)
        return np.tanh(x, out=x)

    def act(
        self, obs: np.ndarray, explore: bool = False, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Action for obs (obs_dim,) -> (act_dim,) float32 in [-1, 1]; also (n, obs_dim).

        With ``explore``: policy + N(0, action_noise) clipped to [-1, 1], replaced with
        probability ``random_action_prob`` by a uniform random action. All randomness comes
        from ``rng`` and each call draws the same number of variates.
        """
        x = np.asarray(obs, dtype=np.float32)
        if x.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"act: obs must have last dim {self.obs_dim}, got {x.shape}")
        if self.normalizer is not None:
            x = self.normalizer.normalize(x)
        a = self._policy_numpy(x)
        if not explore:
            return a
        if rng is None:
            raise ValueError("act(explore=True) needs an np.random.Generator rng")
        cfg = self.config
        noisy = a + rng.normal(0.0, cfg.action_noise, size=a.shape)  # float64
        random_a = rng.uniform(-1.0, 1.0, size=a.shape)
        if a.ndim == 1:  # the rollout path: a python branch is cheaper than np.where
            out = random_a if rng.random() < cfg.random_action_prob else noisy
        else:
            take_random = rng.random(size=(*a.shape[:-1], 1)) < cfg.random_action_prob
            out = np.where(take_random, random_a, noisy)
        return np.clip(out, -1.0, 1.0).astype(np.float32)

    def update_normalizer(self, obs: np.ndarray) -> None:
        """Add observations (n, obs_dim) to the input statistics (no-op when disabled)."""
        if self.normalizer is not None:
            self.normalizer.update(obs)

    # ---------------------------------------------------------------- learning
    def _batch_tensors(
        self, batch: Mapping[str, np.ndarray | torch.Tensor]
    ) -> tuple[torch.Tensor, ...]:
        missing = [k for k in BATCH_KEYS if k not in batch]
        if missing:
            raise ValueError(f"DDPG batch is missing {missing}; needs {list(BATCH_KEYS)}")
        obs = _as_tensor(batch["obs"])  # (B, obs_dim)
        action = _as_tensor(batch["action"])  # (B, act_dim)
        reward = _as_tensor(batch["reward"]).reshape(-1, 1)  # (B, 1)
        next_obs = _as_tensor(batch["next_obs"])  # (B, obs_dim)
        done = _as_tensor(batch["done"]).reshape(-1, 1)  # (B, 1)
        if self.normalizer is not None:
            obs = self.normalizer.normalize(obs)
            next_obs = self.normalizer.normalize(next_obs)
        return obs, action, reward, next_obs, done

    def _critic_loss(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """MSE to the TD target y = r + gamma (1 - done) Q'(s', pi'(s')); also mean Q."""
        with torch.no_grad():
            next_q = self.bounded(self.critic_target(next_obs, self.actor_target(next_obs)))
            y = reward + self.config.gamma * (1.0 - done) * next_q  # (B, 1)
        q = self.critic(obs, action)  # (B, 1)
        return nn.functional.mse_loss(q, y), q.detach().mean()

    def bounded(self, next_q: torch.Tensor) -> torch.Tensor:
        """``next_q`` clipped to at most ``target_q_max`` with ``clip_target_q``, else as is."""
        if self.config.clip_target_q:
            return next_q.clamp(max=self.config.target_q_max)
        return next_q

    def _actor_loss(self, obs: torch.Tensor) -> torch.Tensor:
        """-mean Q(s, pi(s)) with the current critic."""
        return -self.critic(obs, self.actor(obs)).mean()

    def _update(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
    ) -> torch.Tensor:
        """One DDPG update; returns detached (critic_loss, actor_loss, q_mean) as a tensor."""
        critic_loss, q_mean = self._critic_loss(obs, action, reward, next_obs, done)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        actor_loss = self._actor_loss(obs)  # uses the critic just updated
        self.actor_opt.zero_grad(set_to_none=True)
        # Only the actor's grads: the critic's weight grads of this loss would be discarded.
        actor_loss.backward(inputs=self._actor_params)
        self.actor_opt.step()

        with torch.no_grad():  # theta' <- theta' + tau (theta - theta')
            torch._foreach_lerp_(self._actor_target_params, self._actor_params, self.config.tau)
            torch._foreach_lerp_(self._critic_target_params, self._critic_params, self.config.tau)
        self.n_updates += 1
        self._policy_stale = True
        return torch.stack([critic_loss.detach(), actor_loss.detach(), q_mean])

    def update(self, batch: Mapping[str, np.ndarray | torch.Tensor]) -> dict[str, float]:
        """One update from a batch dict (obs, action, reward, next_obs, done)."""
        stats = self._update(*self._batch_tensors(batch)).tolist()
        return dict(zip(STAT_KEYS, stats, strict=True))

    def train(
        self,
        sample_fn: Callable[[int], Mapping[str, np.ndarray | torch.Tensor]],
        n_updates: int,
    ) -> dict[str, float]:
        """Run n_updates updates on batches from sample_fn(batch_size); mean stats.

        Stats are converted to floats once at the end; the numpy policy is refreshed.
        With n_updates == 0 the stats are NaN.
        """
        if n_updates < 0:
            raise ValueError(f"n_updates must be >= 0, got {n_updates}")
        total = torch.zeros(len(STAT_KEYS))
        for _ in range(n_updates):
            total += self._update(*self._batch_tensors(sample_fn(self.config.batch_size)))
        self.sync_policy()
        if n_updates == 0:
            return dict.fromkeys(STAT_KEYS, float("nan"))
        means = (total / n_updates).tolist()
        if not all(math.isfinite(m) for m in means):
            logger.warning("DDPG.train: non-finite losses %s", means)
        return dict(zip(STAT_KEYS, means, strict=True))

    # ----------------------------------------------------------- checkpointing
    def state_dict(self) -> dict[str, Any]:
        """Tensors and plain Python values only: loads with torch.load(weights_only=True)."""
        norm = None
        if self.normalizer is not None:
            norm = {
                k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v
                for k, v in self.normalizer.state_dict().items()
            }
        config = dataclasses.asdict(self.config)
        config["hidden"] = [int(h) for h in self.config.hidden]
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "seed": self.seed,
            "n_updates": self.n_updates,
            "config": config,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "normalizer": norm,
        }

    def policy_state_dict(self) -> dict[str, Any]:
        """The acting half of ``state_dict()``: dimensions, config, actor and input
        normalizer, ~0.6 MB where the whole agent is ~5 MB. Enough to act, evaluate and
        render (``load_policy_state``); not to train on (no critic, no optimizers)."""
        full = DDPG.state_dict(self)
        return {k: full[k] for k in POLICY_STATE_KEYS}

    def load_policy_state(self, state: Mapping[str, Any]) -> None:
        """Load the actor and normalizer of a ``policy_state_dict()`` (or a whole
        ``state_dict()``); dimensions, hidden sizes and normalization must match. The
        critic, targets and optimizers keep their fresh values: such an agent acts, it
        must not be trained on."""
        self._check_compatible(state)
        self.actor.load_state_dict(state["actor"])
        if self.normalizer is not None:
            self.normalizer.load_state_dict(state["normalizer"])
        self.sync_policy()

    def _check_compatible(self, state: Mapping[str, Any]) -> None:
        algorithm = state["config"].get("algorithm", "ddpg")
        if algorithm != self.config.algorithm:
            raise ValueError(f"checkpoint is of a {algorithm} agent, this agent is "
                             f"{self.config.algorithm}")
        if (int(state["obs_dim"]), int(state["act_dim"])) != (self.obs_dim, self.act_dim):
            raise ValueError(
                f"checkpoint dims ({state['obs_dim']}, {state['act_dim']}) do not match "
                f"agent ({self.obs_dim}, {self.act_dim})"
            )
        hidden = tuple(int(h) for h in state["config"]["hidden"])
        if hidden != tuple(self.config.hidden):
            raise ValueError(f"checkpoint hidden {hidden} != agent hidden {self.config.hidden}")
        if (state["normalizer"] is None) != (self.normalizer is None):
            raise ValueError("checkpoint and agent disagree on normalize_inputs")

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from ``state_dict()``; dimensions and hidden sizes must match."""
        require_full_state(state)
        self._check_compatible(state)
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        # Optimizer.load_state_dict keeps CPU tensors it is given (and fused Adam updates
        # them in place): copy, or two agents loaded from one dict would share moments.
        self.actor_opt.load_state_dict(copy.deepcopy(state["actor_opt"]))
        self.critic_opt.load_state_dict(copy.deepcopy(state["critic_opt"]))
        if self.normalizer is not None:
            self.normalizer.load_state_dict(state["normalizer"])
        self.n_updates = int(state["n_updates"])
        self.sync_policy()


def require_full_state(state: Mapping[str, Any]) -> None:
    """ValueError, said plainly, for a policy-only state where training needs the agent."""
    if "critic" not in state:
        raise ValueError("a policy-only state (an exported policy.pt) has no critic or "
                         "optimizers: it can act, not resume training")
