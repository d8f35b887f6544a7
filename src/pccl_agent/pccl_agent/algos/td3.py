"""TD3 (Fujimoto, van Hoof, Meger 2018) as DDPG plus its three changes, nothing else.

1. Clipped double Q: two critics; the TD target takes the smaller of the two target
   critics, ``y = r + gamma (1 - done) min(Q1', Q2')(s', a')``; both critics regress on it.
2. Target policy smoothing: ``a' = clip(pi'(s') + clip(N(0, target_noise), +-c), -1, 1)``.
3. Delayed policy updates: the actor and all targets move once every ``policy_delay``
   critic updates; the actor maximises Q1 only.

Networks, exploration, replay, the numpy acting path, the trainer and checkpoints are
DDPG's (``pccl_agent.algos.ddpg``); the config is the same ``DDPGConfig`` with
``algorithm: td3``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import torch

from pccl_agent.algos.ddpg import DDPG, DDPGConfig, require_full_state
from pccl_agent.algos.networks import Critic, twin_critic_loss


class TD3(DDPG):
    """DDPG with a second critic, smoothed targets and delayed actor updates."""

    def __init__(self, obs_dim: int, act_dim: int, config: DDPGConfig | None = None,
                 seed: int = 0) -> None:
        super().__init__(obs_dim, act_dim, config, seed)
        cfg = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed + 1)  # the second critic starts elsewhere
            self.critic2 = Critic(self.obs_dim, self.act_dim, cfg.hidden)
            noise_seed = int(torch.randint(0, 2**31 - 1, ()).item())
        self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False)
        self._critic_params = [*self.critic.parameters(), *self.critic2.parameters()]
        self._critic_target_params = [*self.critic_target.parameters(),
                                      *self.critic2_target.parameters()]
        # One Adam over both critics: the summed loss has separate gradients per critic,
        # so this equals two optimizers with the same learning rate.
        self.critic_opt = torch.optim.Adam(self._critic_params, cfg.critic_lr, fused=True)
        self._noise = torch.Generator().manual_seed(noise_seed)
        self._last_actor_loss = torch.zeros(())

    def _critic_loss(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor,
                     next_obs: torch.Tensor, done: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        cfg = self.config
        with torch.no_grad():
            next_action = self.actor_target(next_obs)
            noise = torch.randn(next_action.shape, generator=self._noise) * cfg.target_noise
            noise = noise.clamp(-cfg.target_noise_clip, cfg.target_noise_clip)
            next_action = (next_action + noise).clamp(-1.0, 1.0)
            next_q = self.bounded(torch.minimum(self.critic_target(next_obs, next_action),
                                                self.critic2_target(next_obs, next_action)))
            y = reward + cfg.gamma * (1.0 - done) * next_q
        return twin_critic_loss(self.critic, self.critic2, obs, action, y)

    def _update(self, obs: torch.Tensor, action: torch.Tensor, reward: torch.Tensor,
                next_obs: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        critic_loss, q_mean = self._critic_loss(obs, action, reward, next_obs, done)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.n_updates += 1
        if self.n_updates % self.config.policy_delay == 0:
            actor_loss = self._actor_loss(obs)  # Q1 of the critic just updated
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_params)
            self.actor_opt.step()
            with torch.no_grad():
                tau = self.config.tau
                torch._foreach_lerp_(self._actor_target_params, self._actor_params, tau)
                torch._foreach_lerp_(self._critic_target_params, self._critic_params, tau)
            self._last_actor_loss = actor_loss.detach()
            self._policy_stale = True
        return torch.stack([critic_loss.detach(), self._last_actor_loss, q_mean])

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["critic2"] = self.critic2.state_dict()
        state["critic2_target"] = self.critic2_target.state_dict()
        state["td3_noise"] = self._noise.get_state()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        require_full_state(state)
        if "critic2" not in state:
            raise ValueError("checkpoint has no second critic: it is not a TD3 checkpoint")
        self.critic2.load_state_dict(state["critic2"])
        self.critic2_target.load_state_dict(state["critic2_target"])
        self._noise.set_state(state["td3_noise"])
        super().load_state_dict(state)
