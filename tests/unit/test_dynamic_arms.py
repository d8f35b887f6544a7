"""DynamicArms, and the trainer's dynamic arm batch on them: N arms of one
``mujoco.batch.Batch`` end each step where N ``UR5eSim`` given the same increments end, bit
for bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pccl_msgs_py.contract import ContractError
from pccl_sim_bridge.arm_batch import InProcessArmBatch
from pccl_sim_bridge.dynamic_arms import DynamicArms
from pccl_sim_bridge.sim_config import SimConfig
from pccl_sim_bridge.simulator import UR5eSim

NEAR_LIMITS = (2 * math.pi - 0.05, -0.3, math.pi - 0.05, 2 * math.pi - 0.05,
               -2 * math.pi + 0.05, 2 * math.pi - 0.05)
"""A start pose a few centiradians inside five joint limits (the elbow's is pi)."""


def _increments(rng: np.random.Generator, k: int) -> np.ndarray:
    """Large and tiny steps alike: clamped pi/6 moves, and moves that settle in one check."""
    return rng.uniform(-0.6, 0.6, (k, 6)) * rng.uniform(0.001, 1.0, (k, 1))


def _assert_same(arms: DynamicArms, row: int, sim: UR5eSim) -> None:
    np.testing.assert_array_equal(arms.joint_positions[row], sim.joint_positions)
    np.testing.assert_array_equal(arms.joint_velocities[row], sim.data.qvel)


@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_each_row_ends_where_a_simulator_ends(delay: float) -> None:
    config = SimConfig(mode="dynamic", actuation_delay_s=delay)
    arms = DynamicArms(config, 3)
    sims = [UR5eSim(config) for _ in range(3)]
    rng = np.random.default_rng(3)
    for step in range(60):
        incs = _increments(rng, 3)
        arms.step(np.arange(3), incs)
        for i, sim in enumerate(sims):
            sim.step(incs[i])
            _assert_same(arms, i, sim)
        if step == 40:
            arms.reset(np.array([1]))
            sims[1].reset()
            _assert_same(arms, 1, sims[1])


def test_joints_pressed_into_their_limits_end_where_a_simulator_ends() -> None:
    # Outward steps from a pose by five limits: the servos overshoot each limit, so the
    # limit constraints act, and the solver's warm start must carry over as mj_step's does.
    config = SimConfig(mode="dynamic", initial_pose=NEAR_LIMITS)
    arms = DynamicArms(config, 2)
    sims = [UR5eSim(config) for _ in range(2)]
    outward = np.sign(np.asarray(NEAR_LIMITS))
    rng = np.random.default_rng(5)
    beyond = 0
    for _ in range(40):
        incs = outward * rng.uniform(-0.1, 0.5, (2, 6))
        arms.step(np.arange(2), incs)
        for i, sim in enumerate(sims):
            sim.step(incs[i])
            _assert_same(arms, i, sim)
        q = arms.joint_positions
        beyond += int(np.sum((q < config.limits[:, 0]) | (q > config.limits[:, 1])))
    assert beyond > 0  # some joint really was past its limit: the constraints were tested


def test_a_subset_in_any_order_steps_and_the_rest_stay_put() -> None:
    config = SimConfig(mode="dynamic")
    arms = DynamicArms(config, 5)
    sims = {i: UR5eSim(config) for i in (3, 0, 2)}
    rest = arms.joint_positions
    rng = np.random.default_rng(0)
    for _ in range(10):
        incs = _increments(rng, 3)
        arms.step(np.array([3, 0, 2]), incs)
        for inc, i in zip(incs, (3, 0, 2), strict=True):
            sims[i].step(inc)
    for i, sim in sims.items():
        _assert_same(arms, i, sim)
    np.testing.assert_array_equal(arms.joint_positions[[1, 4]], rest[[1, 4]])
    arms.step(np.array([], dtype=np.int64), np.zeros((0, 6)))  # nothing to step: no-op
    with pytest.raises(ValueError, match="distinct"):
        arms.step(np.array([1, 1]), np.zeros((2, 6)))


def test_a_cut_short_move_resumes_from_the_joints_as_the_simulator_does() -> None:
    # A control period just long enough for the move: the dead time plus a heavy arm leave
    # it unsettled, so the next step starts mid-flight.
    config = SimConfig(mode="dynamic", actuation_delay_s=0.2, control_period=0.56)
    arms = DynamicArms(config, 1)
    sim = UR5eSim(config)
    for inc in ([0.5, -0.5, 0.5, 0.5, 0.5, 0.5], [-0.5, 0.5, -0.5, 0.0, 0.0, 0.0]):
        report = sim.step(np.asarray(inc))
        arms.step(np.array([0]), np.asarray([inc]))
        _assert_same(arms, 0, sim)
    assert not report.settled


def test_the_batch_of_the_trainer_uses_them_and_keeps_its_checks() -> None:
    config = SimConfig(mode="dynamic")
    batch = InProcessArmBatch(config, 2)
    seeds = [int(s.generate_state(1)[0])
             for s in np.random.SeedSequence(config.seed).spawn(2)]
    sims = [UR5eSim(dataclasses.replace(config, seed=s)) for s in seeds]
    batch.reset(np.arange(2))
    rng = np.random.default_rng(1)
    for _ in range(8):
        incs = _increments(rng, 2)
        reading = batch.step(np.arange(2), incs)
        for i, sim in enumerate(sims):
            sim.step(incs[i])
            np.testing.assert_array_equal(reading.joint_positions[i], sim.joint_positions)
    before = batch.true_tool_pose7(np.arange(2))
    with pytest.raises(ContractError, match="finite"):
        batch.step(np.arange(2), np.full((2, 6), np.nan))
    with pytest.raises(ValueError, match="distinct"):
        batch.step(np.array([1, 1]), np.zeros((2, 6)))
    np.testing.assert_array_equal(batch.true_tool_pose7(np.arange(2)), before)
    batch.close()


def test_zero_arms_are_refused() -> None:
    with pytest.raises(ValueError, match="n >= 1"):
        DynamicArms(SimConfig(mode="dynamic"), 0)
