"""SimConfig without MuJoCo: validation names the field; move_duration's cubic bounds."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from pccl_sim_bridge.sim_config import MAX_JOINT_VELOCITY, SimConfig, move_duration


def test_the_defaults_validate() -> None:
    SimConfig().validate()
    SimConfig(mode="kinematic").validate()


@pytest.mark.parametrize("field, value, words", [
    ("mode", "fast", "mode must be one of"),
    ("timestep", 0.0, "timestep"),
    ("max_step", 1.0, "max_step"),
    ("max_acceleration", -1.0, "max_acceleration"),
    ("control_period", 0.01, "control_period must be >="),
    ("actuation_delay_s", 2.0, "actuation_delay_s"),
    ("position_noise_std", -0.1, "position_noise_std"),
    ("initial_pose", (0.0,) * 5, "initial_pose"),
    ("initial_pose", (10.0,) * 6, "outside the joint limits"),
])
def test_an_out_of_range_field_is_named(field: str, value, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        dataclasses.replace(SimConfig(), **{field: value}).validate()


def test_move_duration_is_the_slower_of_the_velocity_and_acceleration_bounds() -> None:
    small = np.full(6, 0.01)
    assert move_duration(small, 25.0) == pytest.approx(math.sqrt(6 * 0.01 / 25.0))
    big = np.zeros(6)
    big[0] = 0.5
    by_velocity = 1.5 * 0.5 / float(np.max(MAX_JOINT_VELOCITY[:1]))
    assert move_duration(big, 1e6) == pytest.approx(by_velocity)
    assert move_duration(np.zeros(6), 25.0) == 0.0


def test_importing_it_loads_no_mujoco() -> None:
    code = ("import sys, pccl_sim_bridge.sim_config as m; m.SimConfig().validate(); "
            "sys.exit(1 if 'mujoco' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_the_batched_move_timing_and_schedule_are_the_one_arm_figures_bit_for_bit() -> None:
    """DynamicArms times and ramps k arms at once; UR5eSim one: the same bits per arm."""
    import numpy as np

    from pccl_sim_bridge.sim_config import (
        cubic_servo_command,
        move_duration,
        move_durations,
    )

    rng = np.random.default_rng(0)
    start, delta = rng.uniform(-3, 3, (50, 6)), rng.uniform(-0.6, 0.6, (50, 6))
    gain = rng.uniform(0.01, 0.1, 6)
    durations = move_durations(delta, 25.0)
    one_by_one = [move_duration(row, 25.0) for row in delta]
    assert durations.tolist() == one_by_one
    t = 0.6 * min(one_by_one)
    batch = cubic_servo_command(start, delta, one_by_one, t, gain)
    for i, duration in enumerate(one_by_one):
        np.testing.assert_array_equal(
            batch[i], cubic_servo_command(start[i], delta[i], duration, t, gain))
