"""SAC (Haarnoja et al. 2018, with the learned temperature of the 2018 follow-up) on DDPG's
machinery: same critics' shape, replay, trainer, numpy acting path and checkpoints.

What differs from DDPG, and nothing else:

1. The actor is a squashed Gaussian: the network's last layer gives a mean and a log std per
   action (log std clipped to [-20, 2]); an action is ``tanh(mean + std * N(0, 1))`` and its
   log-probability includes the tanh correction. Acting greedily (evaluation, serving) is
   ``tanh(mean)``; exploring samples from the policy (no extra Gaussian or random actions).
2. Two critics and their targets; the TD target is the soft value of the next state,
   ``y = r + gamma (1 - done) (min(Q1', Q2')(s', a') - alpha log pi(a'|s'))``, ``a' ~ pi``.
3. The actor minimises ``alpha log pi(a|s) - min(Q1, Q2)(s, a)``, ``a ~ pi`` (reparametrised).
4. The temperature ``alpha`` is learned so the policy's entropy tracks ``-act_dim``.
There are no target actor and no delayed updates; both target critics move every update.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from pccl_agent.algos.ddpg import DDPG, DDPGConfig, require_full_state
from pccl_agent.algos.networks import Critic, mlp, twin_critic_loss

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class GaussianActor(nn.Module):
    """pi(a|s): tanh-squashed Gaussian with state-dependent mean and log std."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.act_dim = int(act_dim)
        self.net = mlp(int(obs_dim), tuple(int(h) for h in hidden), 2 * self.act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The greedy action tanh(mean) (B, act_dim)."""
        return torch.tanh(self.net(obs)[..., :self.act_dim])

    def sample(self, obs: torch.Tensor, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparametrised action (B, act_dim) and its log-probability (B, 1)."""
        out = self.net(obs)
        mean = out[..., :self.act_dim]
        log_std = out[..., self.act_dim:].clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator)
        pre = mean + std * noise
        action = torch.tanh(pre)
        # log N(pre; mean, std) - log(1 - tanh(pre)^2), the latter in a stable form
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob -= (2 * (math.log(2) - pre - nn.functional.softplus(-2 * pre))).sum(-1)
        return action, log_prob.unsqueeze(-1)

    def linear_layers(self) -> list[nn.Linear]:
        return [m for m in self.net if isinstance(m, nn.Linear)]


class SAC(DDPG):
    """Soft actor-critic with DDPG's buffer, trainer, acting path and checkpoints."""

    def __init__(self, obs_dim: int, act_dim: int, config: DDPGConfig | None = None,
                 seed: int = 0) -> None:
        super().__init__(obs_dim, act_dim, config, seed)
        cfg = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.actor = GaussianActor(self.obs_dim, self.act_dim, cfg.hidden)
            torch.manual_seed(self.seed + 1)
            self.critic2 = Critic(self.obs_dim, self.act_dim, cfg.hidden)
            noise_seed = int(torch.randint(0, 2**31 - 1, ()).item())
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)  # unused by SAC
        self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._actor_target_params = list(self.actor_target.parameters())
        self._critic_params = [*self.critic.parameters(), *self.critic2.parameters()]
        self._critic_target_params = [*self.critic_target.parameters(),
                                      *self.critic2_target.parameters()]
        self.actor_opt = torch.optim.Adam(self._actor_params, cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self._critic_params, cfg.critic_lr, fused=True)
        self.log_alpha = torch.tensor(math.log(cfg.sac_init_alpha), requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], cfg.actor_lr)
        self.target_entropy = -float(self.act_dim)
        self._noise = torch.Generator().manual_seed(noise_seed)
        self.sync_policy()

    # -- acting: numpy, greedy = tanh(mean), exploring = a sample of the policy ------------
    def _policy_numpy(self, x: np.ndarray) -> np.ndarray:
        return np.tanh(self._policy_linear(x)[..., :self.act_dim])  # (..., 2 act_dim) in

    def act(self, obs: np.ndarray, explore: bool = False,
            rng: np.random.Generator | None = None) -> np.ndarray:
        """Greedy tanh(mean), or with ``explore`` a sample tanh(mean + std N(0, 1))."""
        x = np.asarray(obs, dtype=np.float32)
        if x.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"act: obs must have last dim {self.obs_dim}, got {x.shape}")
        if self.normalizer is not None:
            x = self.normalizer.normalize(x)
        out = self._policy_linear(x)  # (..., 2 act_dim): mean, log std
        mean = out[..., :self.act_dim]
        if not explore:
            return np.tanh(mean).astype(np.float32)
        if rng is None:
            raise ValueError("act(explore=True) needs an np.random.Generator rng")
        log_std = np.clip(out[..., self.act_dim:], LOG_STD_MIN, LOG_STD_MAX)
        sample = mean + np.exp(log_std) * rng.normal(size=mean.shape)
        return np.tanh(sample).astype(np.float32)

    # -- learning -------------------------------------------------------------------------
    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.detach().exp()

    def _critic_loss(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor,
                     next_obs: torch.Tensor, done: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs, self._noise)
            next_q = torch.minimum(self.critic_target(next_obs, next_action),
                                   self.critic2_target(next_obs, next_action))
            y = reward + self.config.gamma * (1.0 - done) * (next_q - self.alpha * next_log_prob)
        return twin_critic_loss(self.critic, self.critic2, obs, action, y)

    def _update(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor,
                next_obs: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        critic_loss, q_mean = self._critic_loss(obs, action, reward, next_obs, done)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        new_action, log_prob = self.actor.sample(obs, self._noise)
        q_new = torch.minimum(self.critic(obs, new_action), self.critic2(obs, new_action))
        actor_loss = (self.alpha * log_prob - q_new).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward(inputs=self._actor_params)
        self.actor_opt.step()

        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()

        with torch.no_grad():
            torch._foreach_lerp_(self._critic_target_params, self._critic_params,
                                 self.config.tau)
        self.n_updates += 1
        self._policy_stale = True
        return torch.stack([critic_loss.detach(), actor_loss.detach(), q_mean])

    # -- checkpoints ----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["critic2"] = self.critic2.state_dict()
        state["critic2_target"] = self.critic2_target.state_dict()
        state["log_alpha"] = self.log_alpha.detach().clone()
        state["alpha_opt"] = self.alpha_opt.state_dict()
        state["sac_noise"] = self._noise.get_state()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        require_full_state(state)
        if "log_alpha" not in state:
            raise ValueError("checkpoint has no temperature: it is not a SAC checkpoint")
        self.critic2.load_state_dict(state["critic2"])
        self.critic2_target.load_state_dict(state["critic2_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.alpha_opt.load_state_dict(copy.deepcopy(state["alpha_opt"]))
        self._noise.set_state(state["sac_noise"])
        super().load_state_dict(state)
