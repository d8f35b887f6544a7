"""The agent's door to the simulator: the SimConfig an arm mode and seed make (an actuation
delay lengthens the control period by as much), and the arms it builds."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_agent.transports.inprocess import (
    inprocess_sim_config,
    make_inprocess_arm,
    make_inprocess_arm_batch,
)
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig


def test_the_config_carries_mode_seed_and_noise() -> None:
    config = inprocess_sim_config("dynamic", seed=11, position_noise_std=0.002)
    assert (config.mode, config.seed, config.position_noise_std) == ("dynamic", 11, 0.002)
    assert config.actuation_delay_s == 0.0
    assert config.control_period == SimConfig().control_period


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.3])
def test_an_actuation_delay_lengthens_the_control_period_by_as_much(delay: float) -> None:
    config = inprocess_sim_config("dynamic", seed=0, actuation_delay_s=delay)
    assert config.actuation_delay_s == delay
    assert config.control_period == pytest.approx(SimConfig().control_period + delay,
                                                  abs=1e-15)


def test_a_bad_mode_is_refused_by_the_sim_config() -> None:
    with pytest.raises(ValueError, match="mode"):
        inprocess_sim_config("teleport", seed=0).validate()


def test_the_arm_uses_the_given_kinematics_and_config() -> None:
    kin = UR5eKinematics()
    arm = make_inprocess_arm(inprocess_sim_config("kinematic", seed=5), kin)
    assert arm.kinematics is kin and arm.sim.config.seed == 5
    assert arm.reset().stamp_ns == 1
    arm.close()


def test_the_batch_has_n_arms_that_step_like_one() -> None:
    config = inprocess_sim_config("kinematic", seed=0)
    batch = make_inprocess_arm_batch(config, 3)
    single = make_inprocess_arm(config)
    idx = np.arange(3)
    batch.reset(idx)
    one = single.reset()
    increment = np.array([0.1, -0.05, 0.02, 0.0, 0.03, -0.1])
    states = batch.step(idx, np.tile(increment, (3, 1)))
    ref = single.step(increment)
    for i in range(3):
        np.testing.assert_allclose(states.joint_positions[i], ref.joint_positions, atol=1e-12)
    assert one.stamp_ns == 1
    batch.close()
