"""The Stable-Baselines3 peer: it trains on the row's env and is judged like a grid run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pccl_agent.research import sb3_peer
from pccl_agent.research.recipes import ANY_POSE_ROW


def test_a_tiny_peer_run_trains_and_is_judged_on_both_arms(tmp_path: Path) -> None:
    out = tmp_path / "peer.json"
    assert sb3_peer.main(["--steps", "300", "--episodes", "2", "--train-freq", "50",
                          "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["row"] == ANY_POSE_ROW and record["steps"] == 300
    assert set(record["results"]) == {"kinematic", "standin"}
    for rungs in record["results"].values():
        assert [r["epsilon"] for r in rungs] == record["ladder"]
        assert all(r["episodes"] == 2 for r in rungs)


def test_the_agent_acts_from_the_uvfa_input_through_the_env_observation() -> None:
    model, env = sb3_peer.train_peer(ANY_POSE_ROW, seed=1, steps=120, train_freq=60,
                                     learning_starts=60)
    policy = sb3_peer.SB3Policy(model, env.task)
    obs, _ = env.reset(seed=3)
    uvfa = env.task.observation(obs["observation"], obs["desired_goal"], 0.01)
    action = policy.agent.act(uvfa)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(action, expected)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    assert env.epsilon == 0.01  # left at the row's final precision for evaluation


@pytest.mark.parametrize("args", [["--steps", "1"], ["--episodes", "0"],
                                  ["--train-freq", "0"], ["--row", "no-such-row"]])
def test_bad_arguments_exit_2(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert sb3_peer.main(args) == 2
    assert capsys.readouterr().err.startswith("sb3_peer: ")
