"""InProcessArmBatch: k arms stepped together answer as k one-arm simulators would."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_msgs_py.contract import ContractError
from pccl_sim_bridge.arm_batch import InProcessArmBatch
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.sim_config import SimConfig


def _increments(rng: np.random.Generator, k: int, scale: float) -> np.ndarray:
    return rng.uniform(-scale, scale, (k, 6))


def test_kinematic_batch_equals_one_arm_per_row() -> None:
    config = SimConfig(mode="kinematic")
    batch = InProcessArmBatch(config, 3)
    singles = [InProcessArm(config) for _ in range(3)]
    reading = batch.reset(np.arange(3))
    for i, arm in enumerate(singles):
        state = arm.reset()
        np.testing.assert_allclose(reading.joint_positions[i], state.joint_positions)
    rng = np.random.default_rng(0)
    for _ in range(40):  # large steps: the clamp to max_step and the joint limits both bite
        inc = _increments(rng, 3, 1.0)
        reading = batch.step(np.arange(3), inc)
        for i, arm in enumerate(singles):
            state = arm.step(inc[i])
            np.testing.assert_allclose(reading.joint_positions[i], state.joint_positions,
                                       atol=1e-12)
            np.testing.assert_allclose(reading.pose7[i, :3], state.ee_position, atol=1e-12)


def test_only_the_indexed_arms_move_and_limits_hold() -> None:
    config = SimConfig(mode="kinematic")
    batch = InProcessArmBatch(config, 4)
    batch.reset(np.arange(4))
    before = batch.true_tool_pose7(np.arange(4))
    for _ in range(30):
        reading = batch.step(np.array([1, 3]), np.full((2, 6), 0.5))
        limits = np.asarray(config.limits)
        assert np.all(reading.joint_positions >= limits[:, 0] - 1e-12)
        assert np.all(reading.joint_positions <= limits[:, 1] + 1e-12)
    after = batch.true_tool_pose7(np.arange(4))
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    assert not np.allclose(after[[1, 3]], before[[1, 3]])


@pytest.mark.parametrize("bad, match", [
    (np.full((2, 6), np.nan), "finite"),
    (np.zeros((2, 5)), r"\(2, 6\)"),
    (np.zeros((3, 6)), r"\(2, 6\)"),
])
def test_bad_increments_are_refused_and_move_nothing(bad: np.ndarray, match: str) -> None:
    batch = InProcessArmBatch(SimConfig(mode="kinematic"), 2)
    batch.reset(np.arange(2))
    before = batch.true_tool_pose7(np.arange(2))
    with pytest.raises(ContractError, match=match):
        batch.step(np.arange(2), bad)
    np.testing.assert_array_equal(batch.true_tool_pose7(np.arange(2)), before)


def test_indices_outside_the_batch_are_refused() -> None:
    batch = InProcessArmBatch(SimConfig(mode="kinematic"), 2)
    with pytest.raises(ValueError, match=r"\[0, 2\)"):
        batch.reset(np.array([0, 2]))
    with pytest.raises(ValueError, match="n >= 1"):
        InProcessArmBatch(SimConfig(mode="kinematic"), 0)


def test_noise_is_per_arm_and_seeded() -> None:
    config = SimConfig(mode="kinematic", position_noise_std=0.01, seed=7)
    a, b = InProcessArmBatch(config, 3), InProcessArmBatch(config, 3)
    ra, rb = a.reset(np.arange(3)), b.reset(np.arange(3))
    np.testing.assert_array_equal(ra.joint_positions, rb.joint_positions)
    assert not np.allclose(ra.joint_positions[0], ra.joint_positions[1])  # own streams

