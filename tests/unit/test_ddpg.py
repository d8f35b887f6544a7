"""DDPG core: config, networks, numpy inference, exact update math, determinism, learning,
checkpoints, and the input normalizer."""

from __future__ import annotations

import copy
import dataclasses
import io
import subprocess
import sys

import numpy as np
import pytest
import torch

from pccl_agent.algos.ddpg import DDPG, STAT_KEYS, DDPGConfig
from pccl_agent.algos.factory import agent_from_state_dict
from pccl_agent.algos.networks import Actor, Critic
from pccl_agent.algos.normalizer import RunningNormalizer

OBS, ACT = 19, 6


def make_batch(rng: np.random.Generator, n: int = 128, obs_dim: int = OBS) -> dict:
    return {
        "obs": rng.standard_normal((n, obs_dim)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
        "reward": rng.uniform(-1, 1, n).astype(np.float32),
        "next_obs": rng.standard_normal((n, obs_dim)).astype(np.float32),
        "done": (rng.random(n) < 0.2).astype(np.float32),
    }


def params_of(agent: DDPG) -> list[torch.Tensor]:
    return [
        p.detach().clone()
        for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
        for p in net.parameters()
    ]


# --------------------------------------------------------------------------- config


def test_config_defaults_are_table_one() -> None:
    cfg = DDPGConfig()
    assert (cfg.gamma, cfg.tau, cfg.actor_lr, cfg.critic_lr) == (0.98, 0.01, 1e-4, 1e-3)
    assert cfg.hidden == (512, 256, 64) and cfg.batch_size == 128
    assert (cfg.action_noise, cfg.random_action_prob, cfg.updates_per_epoch) == (0.1, 0.3, 64)
    assert cfg.normalize_inputs is False and cfg.torch_threads == 1
    cfg.validate()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gamma", 1.5),
        ("gamma", float("nan")),
        ("gamma", 0.0),
        ("tau", 0.0),
        ("actor_lr", -1e-4),
        ("critic_lr", 0.0),
        ("hidden", ()),
        ("hidden", (64, 0)),
        ("batch_size", 0),
        ("action_noise", -0.1),
        ("random_action_prob", 1.1),
        ("updates_per_epoch", -1),
        ("normalize_inputs", 1),
        ("norm_clip", 0.0),
        ("norm_eps", 0.0),
        ("torch_threads", -1),
    ],
)
def test_config_validate_names_field(field: str, value: object) -> None:
    cfg = dataclasses.replace(DDPGConfig(), **{field: value})
    with pytest.raises(ValueError, match=rf"DDPGConfig\.{field} "):
        cfg.validate()
    with pytest.raises(ValueError, match=field):
        DDPG(OBS, ACT, cfg)


@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_clip_target_q_bounds_the_bootstrapped_value_and_only_that(algorithm: str) -> None:
    """With clip_target_q, Q'(s', a') enters the TD target at most target_q_max (the task's
    largest return), so an overestimating target critic cannot feed its excess back; below
    the bound, and with the clip off, the target is unchanged."""
    from pccl_agent.algos.factory import make_agent

    rng = np.random.default_rng(3)
    b = {k: torch.from_numpy(v) for k, v in make_batch(rng, 64).items()}
    reward, done = b["reward"].reshape(-1, 1), b["done"].reshape(-1, 1)

    def loss_with(clip: bool, q_offset: float) -> tuple[float, DDPG]:
        cfg = DDPGConfig(algorithm=algorithm, clip_target_q=clip, target_noise=0.0)
        agent = make_agent(OBS, ACT, cfg, seed=5)
        with torch.no_grad():  # shift every target critic's output by q_offset
            for net in (agent.critic_target, getattr(agent, "critic2_target", None)):
                if net is not None:
                    net.net[-1].bias += q_offset
        loss, _ = agent._critic_loss(b["obs"], b["action"], reward, b["next_obs"], done)
        return loss.item(), agent

    loss_clipped, agent = loss_with(True, 100.0)  # every Q'(s', a') is far above 1
    y = reward + agent.config.gamma * (1.0 - done) * 1.0
    critics = [agent.critic, getattr(agent, "critic2", None)]  # TD3: both regress on y
    expected = sum(torch.nn.functional.mse_loss(c(b["obs"], b["action"]), y).item()
                   for c in critics if c is not None)
    assert loss_clipped == pytest.approx(expected, rel=1e-6)
    assert loss_with(False, 100.0)[0] > 100 * loss_clipped  # off: the excess goes through
    # Targets below the bound are untouched: with Q' shifted well under 1 the clip is a no-op.
    assert loss_with(True, -50.0)[0] == loss_with(False, -50.0)[0]


def test_clip_target_q_is_refused_for_sac_and_must_be_a_bool() -> None:
    with pytest.raises(ValueError, match=r"DDPGConfig\.clip_target_q is for ddpg and td3"):
        DDPGConfig(algorithm="sac", clip_target_q=True).validate()
    with pytest.raises(ValueError, match=r"DDPGConfig\.clip_target_q must be a bool"):
        DDPGConfig(clip_target_q=1).validate()
    with pytest.raises(ValueError, match=r"DDPGConfig\.target_q_max "):
        DDPGConfig(clip_target_q=True, target_q_max=float("nan")).validate()
    assert DDPGConfig().clip_target_q is False  # the paper has no clip


# ------------------------------------------------------------------------- networks


def test_networks_shapes_and_ranges() -> None:
    actor, critic = Actor(OBS, ACT), Critic(OBS, ACT, (32, 16))
    sizes = [m.out_features for m in actor.linear_layers()]
    assert sizes == [512, 256, 64, ACT]
    obs = torch.randn(7, OBS) * 100
    a = actor(obs)
    assert a.shape == (7, ACT) and a.abs().max() <= 1.0
    q = critic(obs, a)
    assert q.shape == (7, 1)
    assert critic.net[0].in_features == OBS + ACT


# ------------------------------------------------------------------------ inference


def test_numpy_actor_matches_torch() -> None:
    agent = DDPG(OBS, ACT, seed=3)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((32, OBS)).astype(np.float32) * 3
    with torch.no_grad():
        ref = agent.actor(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(agent.act(obs), ref, atol=1e-5, rtol=0)
    for i in range(4):  # single observations, the rollout path
        a = agent.act(obs[i])
        assert a.shape == (ACT,) and a.dtype == np.float32
        np.testing.assert_allclose(a, ref[i], atol=1e-5, rtol=0)

    # After updates the numpy copy follows the torch actor (auto-synced on next act).
    agent.update(make_batch(rng))
    with torch.no_grad():
        ref2 = agent.actor(torch.from_numpy(obs)).numpy()
    assert not np.allclose(ref, ref2)
    np.testing.assert_allclose(agent.act(obs), ref2, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="last dim"):
        agent.act(np.zeros(OBS + 1, np.float32))


def test_exploration_uses_only_the_given_rng() -> None:
    agent = DDPG(OBS, ACT, seed=0)
    obs = np.random.default_rng(1).standard_normal(OBS).astype(np.float32)
    torch_state = torch.get_rng_state()
    np_state = np.random.get_state()[1].copy()

    def rollout(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return np.stack([agent.act(obs, explore=True, rng=rng) for _ in range(200)])

    a, b = rollout(5), rollout(5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, rollout(6))
    assert a.min() >= -1.0 and a.max() <= 1.0
    assert torch.equal(torch_state, torch.get_rng_state())
    np.testing.assert_array_equal(np_state, np.random.get_state()[1])
    with pytest.raises(ValueError, match="rng"):
        agent.act(obs, explore=True)
    # Batched observations (e.g. several goals at once) explore row by row.
    many = np.repeat(obs[None], 500, axis=0)
    acts = agent.act(many, explore=True, rng=np.random.default_rng(0))
    assert acts.shape == (500, ACT) and acts.dtype == np.float32
    assert np.abs(acts).max() <= 1.0
    frac = (np.abs(acts - agent.act(obs)).max(axis=1) > 0.5).mean()
    assert 0.2 < frac < 0.35
    np.testing.assert_array_equal(acts, agent.act(many, True, np.random.default_rng(0)))


def test_exploration_modes() -> None:
    obs = np.zeros(OBS, np.float32)
    rng = np.random.default_rng(0)
    greedy = DDPG(OBS, ACT, seed=0).act(obs)

    quiet = DDPG(OBS, ACT, DDPGConfig(action_noise=0.0, random_action_prob=0.0), seed=0)
    np.testing.assert_array_equal(quiet.act(obs, explore=True, rng=rng), greedy)

    noisy = DDPG(OBS, ACT, DDPGConfig(random_action_prob=0.0), seed=0)
    dev = np.stack([noisy.act(obs, True, rng) for _ in range(2000)]) - greedy
    assert abs(dev.std() - 0.1) < 0.01 and abs(dev.mean()) < 0.01

    random = DDPG(OBS, ACT, DDPGConfig(random_action_prob=1.0), seed=0)
    acts = np.stack([random.act(obs, True, rng) for _ in range(2000)])
    assert abs(acts.mean()) < 0.05 and abs(acts.var() - 1 / 3) < 0.03  # U(-1, 1)

    mixed = DDPG(OBS, ACT, seed=0)  # p = 0.3: ~30% of actions far from the policy's
    far = np.abs(np.stack([mixed.act(obs, True, rng) for _ in range(2000)]) - greedy)
    frac = (far.max(axis=1) > 0.5).mean()
    assert 0.22 < frac < 0.32


# ----------------------------------------------------------------- update math


def reference_updates(
    agent0: DDPG, batches: list[dict], cfg: DDPGConfig
) -> tuple[list[torch.Tensor], list[list[float]]]:
    """The straightforward DDPG update, written plainly, from agent0's initial weights."""
    actor = Actor(OBS, ACT, cfg.hidden)
    critic = Critic(OBS, ACT, cfg.hidden)
    actor.load_state_dict(agent0.actor.state_dict())
    critic.load_state_dict(agent0.critic.state_dict())
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, foreach=False)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, foreach=False)
    losses = []
    for b in batches:
        s, a = torch.tensor(b["obs"]), torch.tensor(b["action"])
        r, s2 = torch.tensor(b["reward"]).unsqueeze(1), torch.tensor(b["next_obs"])
        d = torch.tensor(b["done"]).unsqueeze(1)
        with torch.no_grad():
            y = r + cfg.gamma * (1 - d) * critic_t(s2, actor_t(s2))
        q = critic(s, a)
        critic_loss = ((q - y) ** 2).mean()
        critic_opt.zero_grad()
        critic_loss.backward()
        critic_opt.step()
        actor_loss = -critic(s, actor(s)).mean()
        actor_opt.zero_grad()
        actor_loss.backward()
        actor_opt.step()
        with torch.no_grad():
            for net, tgt in ((actor, actor_t), (critic, critic_t)):
                for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                    tp.copy_(cfg.tau * p + (1 - cfg.tau) * tp)
        losses.append([critic_loss.item(), actor_loss.item(), q.mean().item()])
    params = [p.detach() for n in (actor, critic, actor_t, critic_t) for p in n.parameters()]
    return params, losses


def test_update_matches_plain_reference() -> None:
    cfg = DDPGConfig()
    rng = np.random.default_rng(0)
    batches = [make_batch(rng) for _ in range(5)]
    agent = DDPG(OBS, ACT, cfg, seed=11)
    ref_params, ref_losses = reference_updates(agent, batches, cfg)
    stats = [agent.update(b) for b in batches]
    for p, r in zip(params_of(agent), ref_params, strict=True):
        torch.testing.assert_close(p, r, atol=1e-6, rtol=0)
    for s, r in zip(stats, ref_losses, strict=True):
        np.testing.assert_allclose([s[k] for k in STAT_KEYS], r, rtol=1e-5, atol=1e-6)


def test_same_seed_bit_identical_updates() -> None:
    rng = np.random.default_rng(0)
    batches = [make_batch(rng) for _ in range(10)]
    a, b = DDPG(OBS, ACT, seed=4), DDPG(OBS, ACT, seed=4)
    assert all(torch.equal(x, y) for x, y in zip(params_of(a), params_of(b), strict=True))
    assert not torch.equal(params_of(a)[0], params_of(DDPG(OBS, ACT, seed=5))[0])
    for batch in batches:
        a.update(batch)
    it = iter(batches)
    b.train(lambda n: next(it), 10)  # the train() path, tensors accumulated
    assert all(torch.equal(x, y) for x, y in zip(params_of(a), params_of(b), strict=True))


def test_construction_leaves_global_torch_rng_alone() -> None:
    state = torch.get_rng_state()
    DDPG(OBS, ACT, seed=0)
    assert torch.equal(state, torch.get_rng_state())


def test_train_returns_mean_stats_and_accepts_tensors() -> None:
    rng = np.random.default_rng(0)
    batches = [make_batch(rng) for _ in range(4)]
    a, b = DDPG(OBS, ACT, seed=0), DDPG(OBS, ACT, seed=0)
    per_update = [a.update(x) for x in batches]
    it = iter([{k: torch.from_numpy(v) for k, v in x.items()} for x in batches])
    mean = b.train(lambda n: next(it), 4)
    for k in STAT_KEYS:
        assert mean[k] == pytest.approx(np.mean([s[k] for s in per_update]), rel=1e-6)
    assert all(np.isnan(v) for v in b.train(lambda n: batches[0], 0).values())
    with pytest.raises(ValueError, match="missing"):
        b.update({k: v for k, v in batches[0].items() if k != "done"})


def test_learns_one_dimensional_bandit() -> None:
    """reward = -(a - 0.5)^2, done = 1: the greedy action converges near 0.5."""
    agent = DDPG(1, 1, DDPGConfig(), seed=0)
    rng = np.random.default_rng(0)
    obs1 = np.ones(1, np.float32)
    start = float(agent.act(obs1)[0])
    assert abs(start - 0.5) > 0.3

    def sample(n: int) -> dict:
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        o = np.ones((n, 1), np.float32)
        return {"obs": o, "action": a, "reward": -((a[:, 0] - 0.5) ** 2), "next_obs": o,
                "done": np.ones(n, np.float32)}  # fmt: skip

    agent.train(sample, 350)
    stats = agent.train(sample, 50)
    assert abs(float(agent.act(obs1)[0]) - 0.5) < 0.05
    assert stats["critic_loss"] < 5e-3


# ------------------------------------------------------------------ checkpoints


@pytest.mark.parametrize("normalize", [False, True])
def test_state_dict_round_trip_weights_only(normalize: bool) -> None:
    cfg = DDPGConfig(hidden=(32, 16), normalize_inputs=normalize)
    rng = np.random.default_rng(0)
    agent = DDPG(OBS, ACT, cfg, seed=1)
    agent.update_normalizer(rng.standard_normal((50, OBS)) * 3 + 1)
    for _ in range(3):
        agent.update(make_batch(rng))
    blob = io.BytesIO()
    torch.save(agent.state_dict(), blob)
    blob.seek(0)
    state = torch.load(blob, weights_only=True)

    restored = DDPG(OBS, ACT, cfg, seed=99)
    restored.load_state_dict(state)
    rebuilt = agent_from_state_dict(state)
    obs = rng.standard_normal((5, OBS)).astype(np.float32)
    for other in (restored, rebuilt):
        assert other.n_updates == 3
        assert all(
            torch.equal(x, y) for x, y in zip(params_of(agent), params_of(other), strict=True)
        )
        np.testing.assert_array_equal(agent.act(obs), other.act(obs))
    # Optimizer moments came along: the next updates stay bit-identical.
    batch = make_batch(rng)
    for other in (agent, restored, rebuilt):
        other.update(batch)
    for other in (restored, rebuilt):
        assert all(
            torch.equal(x, y) for x, y in zip(params_of(agent), params_of(other), strict=True)
        )
    with pytest.raises(ValueError, match="dims"):
        DDPG(OBS + 1, ACT, cfg).load_state_dict(state)


@pytest.mark.parametrize("algorithm", ["ddpg", "td3", "sac"])
@pytest.mark.parametrize("normalize", [False, True])
def test_policy_state_is_the_actor_and_acts_identically(algorithm: str,
                                                        normalize: bool) -> None:
    """What a run record keeps: a fraction of the agent, acting bit for bit as it does."""
    from pccl_agent.algos.ddpg import POLICY_STATE_KEYS
    from pccl_agent.algos.factory import make_agent

    cfg = DDPGConfig(hidden=(64, 32), normalize_inputs=normalize, algorithm=algorithm)
    rng = np.random.default_rng(0)
    agent = make_agent(OBS, ACT, cfg, seed=1)
    agent.update_normalizer(rng.standard_normal((50, OBS)) * 3 + 1)
    for _ in range(3):
        agent.update(make_batch(rng))
    blob, whole = io.BytesIO(), io.BytesIO()
    torch.save(agent.policy_state_dict(), blob)
    torch.save(agent.state_dict(), whole)
    assert len(blob.getvalue()) < 0.4 * len(whole.getvalue())
    blob.seek(0)
    state = torch.load(blob, weights_only=True)
    assert tuple(state) == POLICY_STATE_KEYS
    fresh = make_agent(OBS, ACT, cfg, seed=99)
    fresh.load_policy_state(state)
    obs = rng.standard_normal((7, OBS)).astype(np.float32)
    np.testing.assert_array_equal(agent.act(obs), fresh.act(obs))
    with pytest.raises(ValueError, match="dims"):
        make_agent(OBS + 1, ACT, cfg).load_policy_state(state)
    with pytest.raises(ValueError, match="hidden"):
        make_agent(OBS, ACT, dataclasses.replace(cfg, hidden=(64, 16))).load_policy_state(state)
    with pytest.raises(ValueError, match="normalize_inputs"):
        make_agent(OBS, ACT, dataclasses.replace(cfg, normalize_inputs=not normalize)
                   ).load_policy_state(state)
    other = "sac" if algorithm != "sac" else "ddpg"
    with pytest.raises(ValueError, match=f"of a {algorithm} agent, this agent is {other}"):
        make_agent(OBS, ACT, dataclasses.replace(cfg, algorithm=other)).load_policy_state(state)
    with pytest.raises(ValueError, match="policy-only"):  # not enough to resume training
        fresh.load_state_dict(state)


def test_load_from_live_state_dict_shares_nothing() -> None:
    """Optimizer.load_state_dict alone would alias the Adam moments of both agents."""
    rng = np.random.default_rng(0)
    cfg = DDPGConfig(hidden=(32, 16))
    agent = DDPG(OBS, ACT, cfg, seed=0)
    agent.update(make_batch(rng))
    clone = DDPG(OBS, ACT, cfg, seed=1)
    clone.load_state_dict(agent.state_dict())
    before = copy.deepcopy(agent.state_dict())
    clone.update(make_batch(rng))
    after = agent.state_dict()
    for opt in ("actor_opt", "critic_opt"):
        for k, st in before[opt]["state"].items():
            for name, v in st.items():
                assert torch.equal(v, after[opt]["state"][k][name]), (opt, k, name)


# ------------------------------------------------------------------- normalizer


def test_normalizer_statistics_and_clip() -> None:
    rng = np.random.default_rng(0)
    data = rng.standard_normal((1000, 3)) * [1.0, 10.0, 0.0] + [5.0, -2.0, 7.0]
    norm = RunningNormalizer(3, clip=5.0, eps=1e-2)
    np.testing.assert_array_equal(norm.normalize(np.ones(3)), np.ones(3))  # identity at first
    for chunk in np.array_split(data, 7):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean, data.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(norm.std[:2], data.std(axis=0)[:2], rtol=1e-9)
    assert norm.std[2] == pytest.approx(1e-2)  # eps floor for a constant input
    x = data[:10]
    y = norm.normalize(x)
    assert y.dtype == np.float32 and np.abs(y).max() <= 5.0
    want = (x[:, :2] - data[:, :2].mean(0)) / data[:, :2].std(0)
    np.testing.assert_allclose(y[:, :2], want, atol=1e-5)
    yt = norm.normalize(torch.from_numpy(x.astype(np.float32)))
    assert isinstance(yt, torch.Tensor)
    np.testing.assert_allclose(yt.numpy(), y, atol=1e-6)
    assert norm.normalize(np.array([0.0, 0.0, 100.0]))[2] == 5.0  # clipped

    other = RunningNormalizer(3)
    other.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(other.normalize(x), y)
    with pytest.raises(ValueError, match="NaN"):
        norm.update(np.array([[np.nan, 0.0, 0.0]]))


def test_ddpg_normalizes_inputs_in_act_and_update() -> None:
    cfg = DDPGConfig(hidden=(32, 16), normalize_inputs=True)
    rng = np.random.default_rng(0)
    agent = DDPG(OBS, ACT, cfg, seed=0)
    agent.update_normalizer(rng.standard_normal((100, OBS)) * 4 + 2)
    obs = rng.standard_normal((3, OBS)).astype(np.float32) * 4 + 2
    with torch.no_grad():
        ref = agent.actor(agent.normalizer.normalize(torch.from_numpy(obs))).numpy()
    np.testing.assert_allclose(agent.act(obs), ref, atol=1e-5, rtol=0)
    plain = DDPG(OBS, ACT, dataclasses.replace(cfg, normalize_inputs=False), seed=0)
    batch = make_batch(rng)
    q_norm, q_plain = agent.update(batch)["q_mean"], plain.update(batch)["q_mean"]
    assert q_norm != q_plain  # same weights, different (normalized) inputs


# -------------------------------------------------------------------- ROS-free


def test_cores_import_without_ros_or_mujoco() -> None:
    code = (
        "import sys\n"
        "for m in ('rclpy', 'mujoco', 'pccl_sim_bridge'): sys.modules[m] = None\n"
        "import pccl_agent.algos.ddpg, pccl_agent.replay.buffer, pccl_agent.algos.networks, "
        "pccl_agent.algos.normalizer\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)




def test_torch_threads_caps_numpy_blas_too() -> None:
    """``act`` is numpy matmuls: its BLAS pool is capped with torch's threads, since a BLAS
    worker waiting for a busy core made a forward pass 10-100x slower (benchmarks.md). In a
    fresh interpreter with no thread variables set, so that BLAS starts at its default."""
    import json
    import os

    code = ("import json, threadpoolctl, torch\n"
            "from pccl_agent.algos.ddpg import DDPG, DDPGConfig\n"
            "def blas(): return [p['num_threads'] for p in threadpoolctl.threadpool_info()"
            " if p['user_api'] == 'blas']\n"
            "before = blas()\n"
            "DDPG(8, 6, DDPGConfig(torch_threads=1), seed=0)\n"
            "print(json.dumps([before, blas(), torch.get_num_threads()]))\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout
    before, after, torch_threads = json.loads(out.strip().splitlines()[-1])
    assert before and len(after) == len(before)  # numpy's OpenBLAS is seen at all
    assert after == [1] * len(before), (before, after)
    assert torch_threads == 1
