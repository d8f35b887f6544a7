"""The algorithm factory: the class a config names, and an agent rebuilt from its state."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.algos.ddpg import DDPG, DDPGConfig
from pccl_agent.algos.factory import AGENT_CLASSES, agent_from_state_dict, make_agent
from pccl_agent.algos.sac import SAC
from pccl_agent.algos.td3 import TD3


@pytest.mark.parametrize("algorithm, cls", [("ddpg", DDPG), ("td3", TD3), ("sac", SAC)])
def test_the_config_names_the_class(algorithm: str, cls: type) -> None:
    agent = make_agent(10, 6, DDPGConfig(algorithm=algorithm, hidden=(16, 16)), seed=1)
    assert type(agent) is cls and AGENT_CLASSES[algorithm] is cls


@pytest.mark.parametrize("algorithm", ["ddpg", "td3", "sac"])
def test_a_state_dict_rebuilds_the_same_agent(algorithm: str) -> None:
    agent = make_agent(10, 6, DDPGConfig(algorithm=algorithm, hidden=(16, 8)), seed=2)
    again = agent_from_state_dict(agent.state_dict())
    assert type(again) is type(agent) and again.config.hidden == (16, 8)
    obs = np.random.default_rng(0).normal(size=(4, 10)).astype(np.float32)
    np.testing.assert_array_equal(again.act(obs), agent.act(obs))
