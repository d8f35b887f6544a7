"""Actor and critic: shapes, the actor's bound, the layers the numpy copy reads, twin loss."""

from __future__ import annotations

import torch

from pccl_agent.algos.networks import Actor, Critic, mlp, twin_critic_loss


def test_mlp_layers_follow_the_hidden_sizes() -> None:
    net = mlp(5, (8, 4), 2)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(5, 8), (8, 4), (4, 2)]


def test_the_actor_is_bounded_and_exposes_its_linear_layers() -> None:
    actor = Actor(7, 3, hidden=(16, 16))
    out = actor(torch.randn(9, 7) * 100)
    assert out.shape == (9, 3) and torch.all(out.abs() <= 1.0)
    assert len(actor.linear_layers()) == 3


def test_the_critic_scores_a_state_action_pair() -> None:
    critic = Critic(7, 3, hidden=(16,))
    assert critic(torch.randn(5, 7), torch.randn(5, 3)).shape == (5, 1)


def test_twin_loss_is_both_critics_regressing_on_one_target() -> None:
    torch.manual_seed(0)
    c1, c2 = Critic(4, 2, (8,)), Critic(4, 2, (8,))
    obs, act, y = torch.randn(6, 4), torch.randn(6, 2), torch.randn(6, 1)
    loss, q_mean = twin_critic_loss(c1, c2, obs, act, y)
    mse = torch.nn.functional.mse_loss
    assert torch.isclose(loss, mse(c1(obs, act), y) + mse(c2(obs, act), y))
    assert torch.isclose(q_mean, c1(obs, act).mean()) and not q_mean.requires_grad
