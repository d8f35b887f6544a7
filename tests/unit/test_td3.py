"""TD3: DDPG plus clipped double Q, target smoothing and delayed actor updates."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from pccl_agent.algos.ddpg import DDPG, DDPGConfig
from pccl_agent.algos.factory import agent_from_state_dict, make_agent
from pccl_agent.algos.td3 import TD3

OBS, ACT = 19, 6


def make_batch(rng: np.random.Generator, n: int = 64) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in {
        "obs": rng.standard_normal((n, OBS)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
        "reward": rng.uniform(-1, 1, n).astype(np.float32),
        "next_obs": rng.standard_normal((n, OBS)).astype(np.float32),
        "done": (rng.random(n) < 0.2).astype(np.float32)}.items()}


def flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_make_agent_picks_the_algorithm() -> None:
    assert type(make_agent(OBS, ACT, DDPGConfig())) is DDPG
    agent = make_agent(OBS, ACT, DDPGConfig(algorithm="td3"))
    assert isinstance(agent, TD3) and isinstance(agent, DDPG)
    assert not torch.equal(flat(agent.critic), flat(agent.critic2))  # two distinct critics
    with pytest.raises(ValueError, match="algorithm"):
        DDPGConfig(algorithm="ppo").validate()
    with pytest.raises(ValueError, match="policy_delay"):
        DDPGConfig(policy_delay=0).validate()


def test_target_is_the_smaller_target_critic_and_both_critics_regress_on_it() -> None:
    agent = TD3(OBS, ACT, DDPGConfig(algorithm="td3", target_noise=0.0), seed=1)
    b = make_batch(np.random.default_rng(0))
    reward, done = b["reward"].reshape(-1, 1), b["done"].reshape(-1, 1)
    with torch.no_grad():
        a2 = agent.actor_target(b["next_obs"])
        q_min = torch.minimum(agent.critic_target(b["next_obs"], a2),
                              agent.critic2_target(b["next_obs"], a2))
        y = reward + agent.config.gamma * (1 - done) * q_min
        expected = (torch.nn.functional.mse_loss(agent.critic(b["obs"], b["action"]), y)
                    + torch.nn.functional.mse_loss(agent.critic2(b["obs"], b["action"]), y))
    loss, _ = agent._critic_loss(b["obs"], b["action"], reward, b["next_obs"], done)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-6)
    # With the critics made different, min() really is taken: it is below Q1' somewhere.
    assert (q_min < agent.critic_target(b["next_obs"], a2)).any()


def test_target_smoothing_noise_is_clipped() -> None:
    cfg = DDPGConfig(algorithm="td3", target_noise=10.0, target_noise_clip=0.05)
    agent = TD3(OBS, ACT, cfg, seed=2)
    b = make_batch(np.random.default_rng(1))
    reward, done = b["reward"].reshape(-1, 1), b["done"].reshape(-1, 1)
    noisy, _ = agent._critic_loss(b["obs"], b["action"], reward, b["next_obs"], done)
    clean = TD3(OBS, ACT, DDPGConfig(algorithm="td3", target_noise=0.0), seed=2)
    base, _ = clean._critic_loss(b["obs"], b["action"], reward, b["next_obs"], done)
    assert noisy.item() != base.item()  # the noise changes the target ...
    assert noisy.item() == pytest.approx(base.item(), rel=0.2)  # ... by at most the clip


def test_actor_and_targets_move_every_policy_delay_updates() -> None:
    agent = TD3(OBS, ACT, DDPGConfig(algorithm="td3", policy_delay=3), seed=3)
    rng = np.random.default_rng(2)
    actor0, target0 = flat(agent.actor), flat(agent.critic_target)
    critic0 = flat(agent.critic2)
    for _ in range(2):
        agent.update(make_batch(rng))
    assert torch.equal(flat(agent.actor), actor0)
    assert torch.equal(flat(agent.critic_target), target0)
    assert not torch.equal(flat(agent.critic2), critic0)  # the critics learn every update
    agent.update(make_batch(rng))
    assert not torch.equal(flat(agent.actor), actor0)
    assert not torch.equal(flat(agent.critic_target), target0)
    assert agent.n_updates == 3


def test_same_seed_same_updates_and_checkpoint_round_trip() -> None:
    cfg = DDPGConfig(algorithm="td3")
    a, b = TD3(OBS, ACT, cfg, seed=4), TD3(OBS, ACT, cfg, seed=4)
    for agent in (a, b):
        rng = np.random.default_rng(5)
        agent.train(lambda n, r=rng: make_batch(r, n), 6)
    assert torch.equal(flat(a.actor), flat(b.actor))
    assert torch.equal(flat(a.critic2), flat(b.critic2))
    buffer = io.BytesIO()
    torch.save(a.state_dict(), buffer)
    buffer.seek(0)
    restored = agent_from_state_dict(torch.load(buffer, weights_only=True))
    assert isinstance(restored, TD3)
    rng_a, rng_r = np.random.default_rng(6), np.random.default_rng(6)
    a.train(lambda n: make_batch(rng_a, n), 4)
    restored.train(lambda n: make_batch(rng_r, n), 4)  # same noise stream, same moments
    assert torch.equal(flat(a.actor), flat(restored.actor))
    assert torch.equal(flat(a.critic2_target), flat(restored.critic2_target))


def test_a_ddpg_checkpoint_is_not_a_td3_one() -> None:
    ddpg = DDPG(OBS, ACT, DDPGConfig(), seed=0)
    with pytest.raises(ValueError, match="not a TD3 checkpoint"):
        TD3(OBS, ACT, DDPGConfig(algorithm="td3")).load_state_dict(ddpg.state_dict())


def test_td3_learns_one_dimensional_bandit() -> None:
    """reward = -(a - 0.5)^2, done = 1: the greedy action converges near 0.5."""
    agent = TD3(1, 1, DDPGConfig(algorithm="td3", policy_delay=1), seed=0)
    rng = np.random.default_rng(0)
    obs1 = np.ones(1, np.float32)

    def sample(n: int) -> dict:
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        o = np.ones((n, 1), np.float32)
        return {"obs": o, "action": a, "reward": -((a[:, 0] - 0.5) ** 2), "next_obs": o,
                "done": np.ones(n, np.float32)}

    agent.train(sample, 400)
    assert abs(float(agent.act(obs1)[0]) - 0.5) < 0.05
