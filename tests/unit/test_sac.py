"""SAC on DDPG's machinery: squashed Gaussian policy, soft targets, learned temperature."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch

from pccl_agent.algos.ddpg import DDPG, DDPGConfig
from pccl_agent.algos.factory import agent_from_state_dict, make_agent
from pccl_agent.algos.sac import SAC

OBS, ACT = 19, 6


def make_batch(rng: np.random.Generator, n: int = 64) -> dict[str, np.ndarray]:
    return {"obs": rng.standard_normal((n, OBS)).astype(np.float32),
            "action": rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
            "reward": rng.uniform(-1, 1, n).astype(np.float32),
            "next_obs": rng.standard_normal((n, OBS)).astype(np.float32),
            "done": (rng.random(n) < 0.2).astype(np.float32)}


def flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_make_agent_builds_sac_and_acting_matches_the_torch_actor() -> None:
    agent = make_agent(OBS, ACT, DDPGConfig(algorithm="sac"), seed=0)
    assert isinstance(agent, SAC)
    obs = np.random.default_rng(0).standard_normal((5, OBS)).astype(np.float32)
    greedy = agent.act(obs)
    with torch.no_grad():
        expected = agent.actor(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(greedy, expected, atol=1e-5)
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    a, b = agent.act(obs, True, rng_a), agent.act(obs, True, rng_b)
    np.testing.assert_array_equal(a, b)  # exploration draws only from the given rng
    assert not np.allclose(a, greedy) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match="sac_init_alpha"):
        DDPGConfig(algorithm="sac", sac_init_alpha=0.0).validate()


def test_log_probability_of_the_squashed_gaussian_is_correct() -> None:
    """Against torch.distributions: Normal log-prob minus log(1 - tanh^2)."""
    agent = SAC(OBS, ACT, DDPGConfig(algorithm="sac"), seed=2)
    obs = torch.randn(256, OBS)
    gen = torch.Generator().manual_seed(3)
    action, log_prob = agent.actor.sample(obs, gen)
    out = agent.actor.net(obs)
    mean, log_std = out[:, :ACT], out[:, ACT:].clamp(-20, 2)
    pre = torch.atanh(action.clamp(-1 + 1e-6, 1 - 1e-6))
    normal = torch.distributions.Normal(mean, log_std.exp())
    ref = (normal.log_prob(pre) - torch.log(1 - action.pow(2) + 1e-12)).sum(-1, keepdim=True)
    ok = (action.abs() < 0.999).all(-1)  # away from saturation, where atanh is exact
    assert ok.sum() > 100
    torch.testing.assert_close(log_prob[ok], ref[ok], atol=2e-3, rtol=1e-3)


def test_temperature_moves_towards_the_target_entropy_and_updates_are_deterministic() -> None:
    cfg = DDPGConfig(algorithm="sac", sac_init_alpha=0.5)
    a, b = SAC(OBS, ACT, cfg, seed=4), SAC(OBS, ACT, cfg, seed=4)
    for agent in (a, b):
        rng = np.random.default_rng(5)
        stats = agent.train(lambda n, r=rng: make_batch(r, n), 8)
    assert all(math.isfinite(v) for v in stats.values())
    assert torch.equal(flat(a.actor), flat(b.actor))
    assert torch.equal(flat(a.critic2_target), flat(b.critic2_target))
    assert a.log_alpha.item() != pytest.approx(math.log(0.5))  # the temperature learns


def test_sac_checkpoint_round_trip_continues_identically() -> None:
    agent = SAC(OBS, ACT, DDPGConfig(algorithm="sac"), seed=6)
    rng = np.random.default_rng(7)
    agent.train(lambda n: make_batch(rng, n), 3)
    buffer = io.BytesIO()
    torch.save(agent.state_dict(), buffer)
    buffer.seek(0)
    restored = agent_from_state_dict(torch.load(buffer, weights_only=True))
    assert isinstance(restored, SAC)
    r1, r2 = np.random.default_rng(8), np.random.default_rng(8)
    agent.train(lambda n: make_batch(r1, n), 3)
    restored.train(lambda n: make_batch(r2, n), 3)
    assert torch.equal(flat(agent.actor), flat(restored.actor))
    assert agent.log_alpha.item() == restored.log_alpha.item()
    with pytest.raises(ValueError, match="not a SAC checkpoint"):
        SAC(OBS, ACT, DDPGConfig(algorithm="sac")).load_state_dict(
            DDPG(OBS, ACT, DDPGConfig()).state_dict())


def test_sac_learns_one_dimensional_bandit() -> None:
    """reward = -(a - 0.5)^2, done = 1: the greedy action converges near 0.5."""
    agent = SAC(1, 1, DDPGConfig(algorithm="sac", sac_init_alpha=0.01), seed=0)
    rng = np.random.default_rng(0)
    obs1 = np.ones(1, np.float32)

    def sample(n: int) -> dict:
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        o = np.ones((n, 1), np.float32)
        return {"obs": o, "action": a, "reward": -((a[:, 0] - 0.5) ** 2), "next_obs": o,
                "done": np.ones(n, np.float32)}

    agent.train(sample, 500)
    assert abs(float(agent.act(obs1)[0]) - 0.5) < 0.1
