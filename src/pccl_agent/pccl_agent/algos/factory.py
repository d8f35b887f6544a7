"""Builds the learner a config names, so no algorithm module has to know the others."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from pccl_agent.algos.ddpg import DDPG, DDPGConfig
from pccl_agent.algos.sac import SAC
from pccl_agent.algos.td3 import TD3

AGENT_CLASSES: dict[str, type[DDPG]] = {"ddpg": DDPG, "td3": TD3, "sac": SAC}
"""``DDPGConfig.algorithm`` -> its class (TD3 and SAC extend DDPG's update)."""


def make_agent(obs_dim: int, act_dim: int, config: DDPGConfig | None = None,
               seed: int = 0) -> DDPG:
    """The agent ``config.algorithm`` names: DDPG, TD3 or SAC."""
    config = config or DDPGConfig()
    return AGENT_CLASSES[config.algorithm](obs_dim, act_dim, config, seed)


def agent_from_state_dict(state: Mapping[str, Any]) -> DDPG:
    """An agent built with a checkpoint's own config and algorithm, then loaded from it."""
    fields = {f.name for f in dataclasses.fields(DDPGConfig)}
    cfg = {k: v for k, v in state["config"].items() if k in fields}
    cfg["hidden"] = tuple(int(h) for h in cfg["hidden"])
    agent = make_agent(int(state["obs_dim"]), int(state["act_dim"]), DDPGConfig(**cfg),
                       seed=int(state["seed"]))
    agent.load_state_dict(state)
    return agent
