"""Actor and critic MLPs for DDPG, built from dimensions so no environment is needed.

Both follow the paper (Table I): hidden layers (512, 256, 64) with ReLU; the actor ends in
tanh (actions in [-1, 1]), the critic in one linear unit (Q-value). The critic's input is
``concat(obs, action)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear-ReLU stack ending in a bare Linear, the shared body of actor and critic."""
    if in_dim <= 0 or out_dim <= 0:
        raise ValueError(f"mlp dimensions must be positive, got in={in_dim} out={out_dim}")
    if any(int(h) <= 0 for h in hidden):
        raise ValueError(f"hidden sizes must be positive, got {tuple(hidden)}")
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, int(h)), nn.ReLU()]
        last = int(h)
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy pi(s) -> a in [-1, 1]^act_dim (tanh output)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (512, 256, 64)) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.net = mlp(self.obs_dim, self.hidden, self.act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))  # (B, act_dim)

    def linear_layers(self) -> list[nn.Linear]:
        """The Linear layers in order (for the numpy inference copy)."""
        return [m for m in self.net if isinstance(m, nn.Linear)]


class Critic(nn.Module):
    """Action-value Q(s, a) -> scalar, input concat(obs, action), linear output."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (512, 256, 64)) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.net = mlp(self.obs_dim + self.act_dim, self.hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], dim=-1))  # (B, 1)


def twin_critic_loss(critic: nn.Module, critic2: nn.Module, obs: torch.Tensor,
                     action: torch.Tensor, y: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """Both critics regress on the one target ``y``; also Q1's mean (TD3 and SAC)."""
    q1 = critic(obs, action)
    loss = nn.functional.mse_loss(q1, y) + nn.functional.mse_loss(critic2(obs, action), y)
    return loss, q1.detach().mean()
