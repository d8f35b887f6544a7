"""The shipped policy: installed with the package, loads weights-only, acts in bounds."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.serving.shipped import SHIPPED_POLICY, shipped_policy_dir
from pccl_agent.training.policy import load_policy


def test_without_a_checkpoint_the_shipped_policy_loads_and_acts() -> None:
    shipped = load_policy(shipped_policy_dir())
    assert shipped.checkpoint_path.parent.name == SHIPPED_POLICY and shipped.epoch == 600
    obs = np.zeros(shipped.task.obs_dim)
    action = shipped.agent.act(obs)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    with pytest.raises(FileNotFoundError, match="not installed"):
        shipped_policy_dir("no-such-policy")
