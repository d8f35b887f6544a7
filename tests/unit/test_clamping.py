"""clamp_setpoint: the per-step cut first, then the joint limits; never a wrap."""

from __future__ import annotations

import math

import numpy as np

from pccl_msgs_py.contract import POSITION_LIMITS
from pccl_sim_bridge.clamping import clamp_setpoint

STEP = math.pi / 6


def test_an_increment_inside_both_bounds_passes_unchanged() -> None:
    start = np.zeros(6)
    inc = np.full(6, 0.1)
    new, step_cut, limit_cut = clamp_setpoint(start, inc, STEP, POSITION_LIMITS)
    np.testing.assert_array_equal(new, inc)
    assert not step_cut and not limit_cut


def test_a_large_increment_is_cut_to_the_step_and_says_so() -> None:
    new, step_cut, limit_cut = clamp_setpoint(np.zeros(6), np.full(6, -2.0), STEP,
                                              POSITION_LIMITS)
    np.testing.assert_allclose(new, -STEP)
    assert step_cut and not limit_cut


def test_a_joint_at_its_limit_stops_there_and_does_not_wrap() -> None:
    start = POSITION_LIMITS[:, 1] - 0.01
    new, step_cut, limit_cut = clamp_setpoint(start, np.full(6, 0.2), STEP, POSITION_LIMITS)
    np.testing.assert_array_equal(new, POSITION_LIMITS[:, 1])
    assert limit_cut and not step_cut


def test_rows_of_many_arms_clamp_each_on_its_own() -> None:
    starts = np.stack([np.zeros(6), POSITION_LIMITS[:, 0] + 0.01])
    incs = np.stack([np.full(6, 0.1), np.full(6, -0.3)])
    new, _, limit_cut = clamp_setpoint(starts, incs, STEP, POSITION_LIMITS)
    np.testing.assert_array_equal(new[0], np.full(6, 0.1))
    np.testing.assert_array_equal(new[1], POSITION_LIMITS[:, 0])
    assert limit_cut
