"""Benchmark: DDPG.update vs a bare torch loop of the same networks, and actor inference.

Budget (docs/DESIGN.md): a DDPG update within 1.5x of the same networks' bare
forward + backward + Adam step. Both loops run in the same process on the same batches,
interleaved in rounds so that a noisy neighbour on the machine hits both alike; the table
reports the median round (and the best round).

    .venv/bin/python benchmarks/bench_ddpg_update.py --updates 2000
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from pccl_agent.algos.ddpg import DDPG, DDPGConfig
from pccl_agent.algos.factory import make_agent
from pccl_agent.algos.networks import Actor, Critic


def make_batches(n: int, batch: int, obs_dim: int, act_dim: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [
        {
            "obs": rng.standard_normal((batch, obs_dim)).astype(np.float32),
            "action": rng.uniform(-1, 1, (batch, act_dim)).astype(np.float32),
            "reward": rng.uniform(-1, 0, batch).astype(np.float32),
            "next_obs": rng.standard_normal((batch, obs_dim)).astype(np.float32),
            "done": (rng.random(batch) < 0.05).astype(np.float32),
        }
        for _ in range(n)
    ]


def bare_loop(obs_dim: int, act_dim: int, cfg: DDPGConfig) -> Callable[[dict], None]:
    """The naive eager update: default Adam, full backward, python-loop soft updates."""
    torch.manual_seed(0)
    actor, critic = Actor(obs_dim, act_dim, cfg.hidden), Critic(obs_dim, act_dim, cfg.hidden)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)

    def step(b: dict) -> None:
        s, a = torch.from_numpy(b["obs"]), torch.from_numpy(b["action"])
        r, s2 = torch.from_numpy(b["reward"]).unsqueeze(1), torch.from_numpy(b["next_obs"])
        d = torch.from_numpy(b["done"]).unsqueeze(1)
        with torch.no_grad():
            y = r + cfg.gamma * (1 - d) * critic_t(s2, actor_t(s2))
        critic_loss = ((critic(s, a) - y) ** 2).mean()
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
                    tp.mul_(1 - cfg.tau).add_(cfg.tau * p)
        critic_loss.item(), actor_loss.item()  # what a logging loop would do

    return step


def time_us(fn: Callable[[], object], n: int) -> float:
    for _ in range(min(n, 200)):
        fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument("--updates", type=int, default=2000, help="updates per variant")
    ap.add_argument("--rounds", type=int, default=10, help="interleaved rounds")
    ap.add_argument("--obs-dim", type=int, default=25)
    ap.add_argument("--act-dim", type=int, default=6)
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    ap.add_argument("--infer-calls", type=int, default=20000)
    ap.add_argument(
        "--compile",
        action="store_true",
        help="also time DDPG with torch.compile'd loss functions (reports compile time)",
    )
    args = ap.parse_args()

    cfg = DDPGConfig(batch_size=args.batch_size, torch_threads=args.threads)
    torch.set_num_threads(args.threads)
    batches = make_batches(16, args.batch_size, args.obs_dim, args.act_dim, seed=0)
    per_round = max(1, args.updates // args.rounds)

    bare = bare_loop(args.obs_dim, args.act_dim, cfg)
    agent = DDPG(args.obs_dim, args.act_dim, cfg, seed=0)
    agent_train = DDPG(args.obs_dim, args.act_dim, cfg, seed=0)
    counter = iter(range(1 << 62))

    def run_bare(n: int) -> None:
        for i in range(n):
            bare(batches[i % 16])

    def run_update(n: int) -> None:
        for i in range(n):
            agent.update(batches[i % 16])

    def run_train(n: int) -> None:
        agent_train.train(lambda _bs: batches[next(counter) % 16], n)

    td3 = make_agent(args.obs_dim, args.act_dim,
                     dataclasses.replace(cfg, algorithm="td3"), seed=0)

    def run_td3(n: int) -> None:
        td3.train(lambda _bs: batches[next(counter) % 16], n)

    variants: dict[str, Callable[[int], None]] = {
        "bare torch loop (default Adam, naive soft update)": run_bare,
        "DDPG.update (one call per update)": run_update,
        "DDPG.train (trainer path)": run_train,
        "TD3.train (two critics, actor every 2nd update)": run_td3,
    }
    compile_s = None
    if args.compile:
        agent_c = DDPG(args.obs_dim, args.act_dim, cfg, seed=0)
        agent_c._critic_loss = torch.compile(agent_c._critic_loss)
        agent_c._actor_loss = torch.compile(agent_c._actor_loss)
        t0 = time.perf_counter()
        agent_c.train(lambda _bs: batches[0], 3)
        compile_s = time.perf_counter() - t0
        variants["DDPG.train + torch.compile(losses)"] = lambda n: agent_c.train(
            lambda _bs: batches[next(counter) % 16], n
        )

    for run in variants.values():  # warm-up
        run(20)
    ms: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(args.rounds):
        for name, run in variants.items():
            t0 = time.perf_counter()
            run(per_round)
            ms[name].append((time.perf_counter() - t0) / per_round * 1e3)

    obs = batches[0]["obs"][0].copy()
    obs_t = torch.from_numpy(obs)
    with torch.no_grad():
        torch_us = time_us(lambda: agent.actor(obs_t), args.infer_calls)
    numpy_us = time_us(lambda: agent.act(obs), args.infer_calls)
    rng = np.random.default_rng(0)
    explore_us = time_us(lambda: agent.act(obs, True, rng), args.infer_calls)

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"machine: {cpu}, {os.cpu_count()} cores, torch {torch.__version__}, "
        f"threads {torch.get_num_threads()}, load avg {load[0]:.2f} (at end)"
    )
    print(
        f"networks {cfg.hidden}, obs {args.obs_dim}, act {args.act_dim}, batch "
        f"{args.batch_size}, {per_round * args.rounds} updates per variant in "
        f"{args.rounds} interleaved rounds\n"
    )
    base = statistics.median(ms[next(iter(ms))])
    print("| variant | ms/update (median round) | best round | updates/s | vs bare |")
    print("|---|---:|---:|---:|---:|")
    for name, vals in ms.items():
        med = statistics.median(vals)
        print(f"| {name} | {med:.3f} | {min(vals):.3f} | {1e3 / med:.0f} | {med / base:.2f}x |")
    if compile_s is not None:
        print(f"\ntorch.compile: first 3 updates (compile) took {compile_s:.1f} s")
    print(f"\n192,000 updates (paper protocol) at the DDPG.train median: "
          f"{statistics.median(ms['DDPG.train (trainer path)']) * 3.2:.1f} min\n")  # fmt: skip
    print("| actor inference, one observation | us/call |")
    print("|---|---:|")
    print(f"| torch (no_grad) | {torch_us:.1f} |")
    print(f"| numpy (DDPG.act, greedy) | {numpy_us:.1f} |")
    print(f"| numpy (DDPG.act, explore) | {explore_us:.1f} |")


if __name__ == "__main__":
    main()
