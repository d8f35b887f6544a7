"""The agent learns to reach: a small seeded run's evaluation success rises by a stated margin.

Every other test checks that training computes what it should; this one checks that what it
computes is learning. 40 epochs of the precise recipe on ten in-process arms, trained at a
fixed epsilon of 0.2, evaluated greedily on 50 fixed goals at 0.3 m / 0.3 rad before and
after. Measured on this project's machines (seeds 0 and 1): 0.00 before, 0.24 and 0.26
after; the test asks for a rise of at least 0.12, half of that, so another CPU's rounding
(which changes a run's path but not whether it learns) cannot fail it, while a trainer that
learns nothing (a broken update, a sign error in the reward, replay that stores the wrong
transitions) stays at ~0 and does.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pccl_agent.config import ExperimentConfig, apply_overrides, preset_overrides
from pccl_agent.training.trainer import ScheduleEpsilon, Trainer
from pccl_agent.transports.inprocess import make_inprocess_arm, make_inprocess_arm_batch
from pccl_sim_bridge.sim_config import SimConfig

EPOCHS = 40
TRAIN_EPSILON = 0.2
EVAL_EPSILON = 0.3
MIN_RISE = 0.12


@pytest.mark.slow
def test_a_small_seeded_run_learns_to_reach(tmp_path: Path) -> None:
    config = ExperimentConfig()
    apply_overrides(config, preset_overrides("precise"))
    apply_overrides(config, {
        "train": {"transport": "inproc", "num_arms": 10, "epochs": EPOCHS, "seed": 0,
                  "eval_every": 10**6, "eval_goals": 50, "buffer_size": 100_000,
                  "persist_replay": False, "tensorboard": False, "progress": False},
        "curriculum": {"e0": TRAIN_EPSILON, "em": TRAIN_EPSILON, "decay_epochs": 1},
        "ddpg": {"hidden": [256, 256]}})
    sim = SimConfig(mode="kinematic", seed=0)
    trainer = Trainer(config, make_inprocess_arm(sim), ScheduleEpsilon(config.curriculum),
                      tmp_path, arm_batch=make_inprocess_arm_batch(sim, 10))
    before = trainer.evaluate(EVAL_EPSILON)
    for epoch in range(EPOCHS):
        trainer.train_epoch(epoch)
    after = trainer.evaluate(EVAL_EPSILON)
    assert after["success"] - before["success"] >= MIN_RISE, (before, after)
    assert after["pos_err"] < before["pos_err"], (before, after)
