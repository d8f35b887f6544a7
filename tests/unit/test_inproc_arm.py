"""InProcessArm: the contract's answer to each command (joint angles plus their FK pose),
stamps that identify each answer, noise restartable by seed, and the true tool pose an
evaluation judges success on, apart from what the noisy sensors report."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_msgs_py.contract import MAX_STEP_RAD, PAPER_INITIAL_POSE
from pccl_sim_bridge.inproc_arm import InProcessArm, arm_state
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig

KIN = UR5eKinematics()
STEP = np.array([0.05, -0.04, 0.03, 0.02, -0.01, 0.06])


def _fk7(q: np.ndarray) -> np.ndarray:
    pose = KIN.fk(q)
    return np.concatenate([pose.position, pose.quat_xyzw])


@pytest.fixture
def arm():
    arm = InProcessArm(SimConfig(mode="kinematic"), KIN)
    yield arm
    arm.close()


def test_each_answer_is_the_joint_angles_and_their_fk_pose(arm: InProcessArm) -> None:
    state = arm.reset()
    np.testing.assert_allclose(state.joint_positions, PAPER_INITIAL_POSE, atol=1e-12)
    after = arm.step(STEP)
    np.testing.assert_allclose(after.joint_positions, state.joint_positions + STEP, atol=1e-12)
    np.testing.assert_array_equal(np.concatenate([after.ee_position, after.ee_quat_xyzw]),
                                  _fk7(after.joint_positions))
    assert arm.last_report is not None
    np.testing.assert_array_equal(arm.last_report.position, after.joint_positions)


def test_a_step_beyond_the_limit_is_clamped_as_the_sim_node_would(arm: InProcessArm) -> None:
    start = arm.reset()
    after = arm.step(np.full(6, 10.0))
    np.testing.assert_allclose(after.joint_positions - start.joint_positions,
                               np.full(6, MAX_STEP_RAD), atol=1e-12)
    assert arm.last_report.step_clamped


def test_stamps_start_at_1_and_rise_by_one_across_resets_and_steps(arm: InProcessArm) -> None:
    stamps = [arm.reset().stamp_ns, arm.step(STEP).stamp_ns, arm.step(np.zeros(6)).stamp_ns,
              arm.reset().stamp_ns, arm.step(STEP).stamp_ns]
    assert stamps == [1, 2, 3, 4, 5]
    other = InProcessArm(SimConfig(mode="kinematic"), KIN)  # each arm counts on its own
    assert other.reset().stamp_ns == 1


def test_the_true_tool_pose_ignores_the_sensor_noise() -> None:
    arm = InProcessArm(SimConfig(mode="kinematic", position_noise_std=0.01, seed=3), KIN)
    arm.reset()
    state = arm.step(STEP)
    true_q = arm.sim.joint_positions
    assert not np.allclose(state.joint_positions, true_q, atol=1e-4)  # the sensors lie
    np.testing.assert_array_equal(arm.true_tool_pose7(), _fk7(true_q))
    # the reported pose is the FK of the reported (noisy) angles, as on a real arm
    np.testing.assert_array_equal(np.concatenate([state.ee_position, state.ee_quat_xyzw]),
                                  _fk7(state.joint_positions))


def test_reseed_restarts_the_noise() -> None:
    def readings(arm: InProcessArm) -> np.ndarray:
        arm.reset()
        return np.stack([arm.step(STEP).joint_positions for _ in range(3)])

    a = InProcessArm(SimConfig(mode="kinematic", position_noise_std=0.01, seed=1), KIN)
    b = InProcessArm(SimConfig(mode="kinematic", position_noise_std=0.01, seed=2), KIN)
    a.reseed(7)
    b.reseed(7)
    np.testing.assert_array_equal(readings(a), readings(b))
    a.reseed(8)
    b.reseed(7)
    assert not np.array_equal(readings(a), readings(b))


def test_arm_state_is_the_report_and_its_fk_under_the_given_stamp(arm: InProcessArm) -> None:
    report = arm.sim.reset()
    state = arm_state(report, KIN, stamp_ns=42)
    assert state.stamp_ns == 42
    np.testing.assert_array_equal(state.joint_positions, report.position)
    np.testing.assert_array_equal(np.concatenate([state.ee_position, state.ee_quat_xyzw]),
                                  _fk7(report.position))


def test_the_in_process_arm_is_always_ready(arm: InProcessArm) -> None:
    arm.wait_until_ready(0.0)  # never raises, never waits
    arm.close()
    arm.close()  # closing twice is harmless
