"""UR5eSim and clamp_setpoint: limits, clamping, refusal, determinism, dynamics.

Property tests (hypothesis) drive the kinematic simulator with arbitrary finite increments,
huge ones included: the setpoint never leaves the joint limits, no step moves a joint by more
than ``max_step``, and a limit stops a joint AT the limit (never wraps). Dynamic mode is
checked for settling where kinematic mode goes, for determinism, and for the joint velocity
limit (sampled at every physics substep through MuJoCo's control callback).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pccl_msgs_py.contract import (
    MAX_JOINT_VELOCITY,
    MAX_STEP_RAD,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    ContractError,
)
from pccl_sim_bridge.simulator import SimConfig, UR5eSim, clamp_setpoint, move_duration

LO, HI = POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1]
FLOAT_EPS = 1e-12
"""Rounding allowance on ``setpoint + increment`` (values up to 2 pi)."""

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
huge_or_small = st.one_of(
    finite,
    st.floats(min_value=-1.0, max_value=1.0),
    st.sampled_from([0.0, -0.0, MAX_STEP_RAD, -MAX_STEP_RAD, 1e300, -1e300, 5e-324]),
)
increments = st.lists(huge_or_small, min_size=NUM_JOINTS, max_size=NUM_JOINTS).map(np.array)


@st.composite
def in_limits(draw: st.DrawFn, limits: np.ndarray = POSITION_LIMITS) -> np.ndarray:
    """A joint vector inside ``limits``, often exactly on or next to a limit."""
    out = []
    for lo, hi in limits:
        out.append(draw(st.one_of(
            st.floats(min_value=lo, max_value=hi),
            st.sampled_from([lo, hi, lo + 1e-9, hi - 1e-9, np.nextafter(hi, 0.0)]),
        )))
    return np.array(out)


@pytest.fixture(scope="module")
def kinematic_sim() -> UR5eSim:
    return UR5eSim(SimConfig(mode="kinematic"))


def full_state(sim: UR5eSim) -> tuple[np.ndarray, ...]:
    d = sim.data
    return (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), np.array([d.time]),
            sim.setpoint.copy(), d.act.copy(), d.qacc_warmstart.copy())


# -- clamp_setpoint -----------------------------------------------------------------------
@settings(max_examples=500, deadline=None)
@given(setpoint=in_limits(), increment=increments)
def test_clamp_setpoint_stays_in_limits_and_within_max_step(setpoint: np.ndarray,
                                                            increment: np.ndarray) -> None:
    new, step_clamped, limit_clamped = clamp_setpoint(setpoint, increment, MAX_STEP_RAD,
                                                      POSITION_LIMITS)
    assert np.all(new >= LO) and np.all(new <= HI)
    assert np.all(np.abs(new - setpoint) <= MAX_STEP_RAD + FLOAT_EPS)
    # Never wraps: a joint moves in the commanded direction or not at all.
    moved = new - setpoint
    assert np.all((moved == 0) | (np.sign(moved) == np.sign(increment)))
    assert step_clamped == bool(np.any(np.abs(increment) > MAX_STEP_RAD))
    raw = setpoint + np.clip(increment, -MAX_STEP_RAD, MAX_STEP_RAD)
    assert limit_clamped == bool(np.any((raw < LO) | (raw > HI)))
    # A joint that was pushed past a limit sits exactly on it.
    np.testing.assert_array_equal(new[raw > HI], HI[raw > HI])
    np.testing.assert_array_equal(new[raw < LO], LO[raw < LO])


@st.composite
def limits_and_setpoint(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float]:
    lows = draw(st.lists(st.floats(-10, 10), min_size=6, max_size=6))
    widths = draw(st.lists(st.floats(0, 10), min_size=6, max_size=6))
    limits = np.array([[lo, lo + w] for lo, w in zip(lows, widths, strict=True)])
    max_step = draw(st.floats(min_value=1e-6, max_value=MAX_STEP_RAD))
    return limits, draw(in_limits(limits)), max_step


@settings(max_examples=300, deadline=None)
@given(case=limits_and_setpoint(), increment=increments)
def test_clamp_setpoint_any_limits(case: tuple[np.ndarray, np.ndarray, float],
                                   increment: np.ndarray) -> None:
    limits, setpoint, max_step = case
    new, _, _ = clamp_setpoint(setpoint, increment, max_step, limits)
    assert np.all(new >= limits[:, 0]) and np.all(new <= limits[:, 1])
    assert np.all(np.abs(new - setpoint) <= max_step + 1e-9)


@pytest.mark.parametrize(("joint", "start", "increment", "expected"), [
    (2, 3.1, 0.2, math.pi),  # the elbow stops at +pi, it does not jump to -pi
    (2, -3.1, -0.2, -math.pi),
    (2, 3.1, 100.0, math.pi),  # huge: cut to max_step, then to the limit
    (0, 2 * math.pi - 0.01, 0.5, 2 * math.pi),
    (5, -2 * math.pi + 0.01, -1e300, -2 * math.pi),
    (3, 2 * math.pi, 0.3, 2 * math.pi),  # already at the limit: stays
])
def test_increment_crossing_a_limit_stops_at_the_limit(kinematic_sim: UR5eSim, joint: int,
                                                       start: float, increment: float,
                                                       expected: float) -> None:
    pose = np.array(PAPER_INITIAL_POSE)
    pose[joint] = start
    kinematic_sim.reset(pose)
    inc = np.zeros(NUM_JOINTS)
    inc[joint] = increment
    report = kinematic_sim.step(inc)
    assert report.position[joint] == expected
    assert kinematic_sim.joint_positions[joint] == expected
    assert report.limit_clamped
    assert report.step_clamped == (abs(increment) > MAX_STEP_RAD)
    others = np.arange(NUM_JOINTS) != joint
    np.testing.assert_array_equal(report.position[others], pose[others])
    # Coming back from the limit works normally.
    back = kinematic_sim.step(-0.1 * np.sign(inc))
    assert back.position[joint] == pytest.approx(expected - 0.1 * math.copysign(1, increment))
    assert not back.limit_clamped


# -- UR5eSim.step, kinematic ---------------------------------------------------------------
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(start=in_limits(), seq=st.lists(increments, min_size=1, max_size=30))
def test_kinematic_step_sequence_stays_in_limits(start: np.ndarray,
                                                 seq: list[np.ndarray]) -> None:
    sim = _shared_kinematic_sim()
    sim.reset(start)
    previous = start.copy()
    for increment in seq:
        report = sim.step(increment)
        q = sim.joint_positions
        assert np.all(q >= LO) and np.all(q <= HI)
        assert np.all(report.setpoint >= LO) and np.all(report.setpoint <= HI)
        assert np.all(np.abs(q - previous) <= MAX_STEP_RAD + FLOAT_EPS)
        moved = q - previous
        assert np.all((moved == 0) | (np.sign(moved) == np.sign(increment)))
        np.testing.assert_array_equal(report.position, q)  # no noise configured
        np.testing.assert_array_equal(report.setpoint, q)  # ideal tracking
        assert report.settled and report.sim_time == 0.0
        assert np.all(report.velocity == 0.0)
        assert report.step_clamped == bool(np.any(np.abs(increment) > MAX_STEP_RAD))
        previous = q


_SHARED: dict[str, UR5eSim] = {}


def _shared_kinematic_sim() -> UR5eSim:
    """One simulator for all hypothesis examples (a fixture is not reset between them)."""
    if "sim" not in _SHARED:
        _SHARED["sim"] = UR5eSim(SimConfig(mode="kinematic"))
    return _SHARED["sim"]


def test_kinematic_step_matches_hand_integration() -> None:
    sim = UR5eSim(SimConfig(mode="kinematic"))
    rng = np.random.default_rng(7)
    expected = np.array(PAPER_INITIAL_POSE)
    for _ in range(1000):
        inc = rng.uniform(-1.5, 1.5, NUM_JOINTS) * MAX_STEP_RAD
        expected = np.clip(expected + np.clip(inc, -MAX_STEP_RAD, MAX_STEP_RAD), LO, HI)
        np.testing.assert_array_equal(sim.step(inc).position, expected)


BAD_INCREMENTS = {
    "nan": [0.1, np.nan, 0.0, 0.0, 0.0, 0.0],
    "inf": [0.1, 0.0, np.inf, 0.0, 0.0, 0.0],
    "-inf": [0.0, 0.0, 0.0, 0.0, 0.0, -np.inf],
    "five": [0.1] * 5,
    "seven": [0.1] * 7,
    "empty": [],
    "matrix": [[0.1] * 6],
}


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("bad", list(BAD_INCREMENTS.values()), ids=list(BAD_INCREMENTS))
def test_invalid_increment_raises_and_leaves_state_unchanged(mode: str, bad: list) -> None:
    sim = UR5eSim(SimConfig(mode=mode, position_noise_std=0.01, seed=3))
    sim.step(np.full(NUM_JOINTS, 0.1))
    before = full_state(sim)
    rng_before = sim._rng.bit_generator.state
    with pytest.raises(ContractError):
        sim.step(np.array(bad, dtype=np.float64))
    for a, b in zip(before, full_state(sim), strict=True):
        np.testing.assert_array_equal(a, b)
    assert sim._rng.bit_generator.state == rng_before  # no noise drawn for a refused step
    assert sim.step(np.zeros(NUM_JOINTS)).settled  # and the sim still works


# -- determinism ---------------------------------------------------------------------------
@pytest.mark.parametrize("noise", [0.0, 0.002])
@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_same_config_and_seed_is_bit_identical(mode: str, noise: float) -> None:
    config = dict(mode=mode, position_noise_std=noise, seed=11)
    a, b = UR5eSim(SimConfig(**config)), UR5eSim(SimConfig(**config))
    rng = np.random.default_rng(5)
    for k in range(40):
        if k == 20:
            ra, rb = a.reset(), b.reset()
            np.testing.assert_array_equal(ra.position, rb.position)
        inc = rng.uniform(-1, 1, NUM_JOINTS) * MAX_STEP_RAD
        ra, rb = a.step(inc), b.step(inc)
        for field in ("position", "velocity", "effort", "setpoint"):
            np.testing.assert_array_equal(getattr(ra, field), getattr(rb, field))
        assert (ra.settled, ra.sim_time) == (rb.settled, rb.sim_time)
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


def test_noise_depends_on_seed_and_reset_seed_restarts_it() -> None:
    a = UR5eSim(SimConfig(mode="kinematic", position_noise_std=0.01, seed=1))
    b = UR5eSim(SimConfig(mode="kinematic", position_noise_std=0.01, seed=2))
    inc = np.full(NUM_JOINTS, 0.1)
    pa, pb = a.step(inc).position, b.step(inc).position
    assert not np.array_equal(pa, pb)
    np.testing.assert_array_equal(a.joint_positions, b.joint_positions)  # truth is exact
    assert np.max(np.abs(pa - a.joint_positions)) < 0.1  # noise of std 0.01
    first = a.reset(seed=9).position
    again = a.reset(seed=9).position
    np.testing.assert_array_equal(first, again)


# -- dynamic mode --------------------------------------------------------------------------
def test_dynamic_settles_where_kinematic_goes() -> None:
    dyn = UR5eSim(SimConfig(mode="dynamic"))
    kin = UR5eSim(SimConfig(mode="kinematic"))
    tol = dyn.config.settle_position_tol
    rng = np.random.default_rng(3)
    for _ in range(8):
        inc = rng.uniform(-0.3, 0.3, NUM_JOINTS)
        rd, rk = dyn.step(inc), kin.step(inc)
        assert rd.settled, rd
        assert 0 < rd.sim_time <= dyn.config.control_period
        np.testing.assert_array_equal(rd.setpoint, rk.setpoint)
        assert np.max(np.abs(rd.position - rk.position)) <= tol + 1e-6
        assert np.max(np.abs(rd.velocity)) <= dyn.config.settle_velocity_tol
    # A full-size step on every joint, both directions, also settles.
    for sign in (1.0, -1.0):
        rd, rk = dyn.step(sign * np.full(6, MAX_STEP_RAD)), kin.step(sign * np.full(6, 1.0))
        assert rd.settled
        assert np.max(np.abs(rd.position - rk.position)) <= tol + 1e-6


def test_actuation_delay_holds_the_previous_command_then_moves() -> None:
    delay = 0.05
    plain = UR5eSim(SimConfig(mode="dynamic"))
    late = UR5eSim(SimConfig(mode="dynamic", actuation_delay_s=delay))
    increment = np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.25])
    a, b = plain.step(increment), late.step(increment)
    assert a.settled and b.settled
    # Same motion, shifted by the dead time (to the settle-check granularity of 20 ms).
    chunk = late.config.substeps_per_check * late.config.timestep
    assert a.sim_time + delay - chunk <= b.sim_time <= a.sim_time + delay + chunk
    np.testing.assert_allclose(a.position, b.position, atol=2 * late.config.settle_position_tol)
    # During the dead time nothing moves: a step budget shorter than the delay ends unmoved.
    frozen = UR5eSim(SimConfig(mode="dynamic", actuation_delay_s=0.2, control_period=0.6))
    start = frozen.joint_positions
    frozen.config.control_period = 0.1  # less than the delay (bypasses validation on purpose)
    report = frozen.step(increment)
    assert not report.settled
    np.testing.assert_allclose(report.position, start, atol=1e-4)


def test_dynamic_zero_increment_holds_still() -> None:
    sim = UR5eSim(SimConfig(mode="dynamic"))
    q0 = sim.joint_positions
    report = sim.step(np.zeros(NUM_JOINTS))
    assert report.settled
    assert np.max(np.abs(report.position - q0)) < 1e-6  # gravity is compensated


@contextmanager
def substep_velocities() -> Iterator[list[float]]:
    """max |qvel| after every physics substep, recorded by MuJoCo's control callback.

    The callback is global to MuJoCo: install it only around stepping (model compilation
    runs the pipeline too), and always remove it.
    """
    peaks: list[float] = []

    def record(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        peaks.append(float(np.max(np.abs(data.qvel))))

    mujoco.set_mjcb_control(record)
    try:
        yield peaks
    finally:
        mujoco.set_mjcb_control(None)


VELOCITY_TOL = 1.05
"""Allowed overshoot of the joint velocity limit (ratio)."""


def _random_steps(sim: UR5eSim, amplitude: float, n: int, seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    reported = []
    for k in range(n):
        if k % 50 == 0:
            sim.reset()
        reported.append(float(np.max(np.abs(sim.step(rng.uniform(-1, 1, 6) * amplitude)
                                            .velocity))))
    return reported


def test_dynamic_respects_velocity_limit_for_moderate_steps() -> None:
    sim = UR5eSim(SimConfig(mode="dynamic", substeps_per_check=1))
    with substep_velocities() as peaks:
        _random_steps(sim, amplitude=0.4, n=150, seed=0)
    assert len(peaks) > 150 * 10
    assert max(peaks) <= VELOCITY_TOL * float(np.min(MAX_JOINT_VELOCITY))


def test_move_duration_ramp_peaks_at_or_below_velocity_limit() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        delta = rng.uniform(-1, 1, 6) * MAX_STEP_RAD
        duration = move_duration(delta, 40.0)
        assert np.all(1.5 * np.abs(delta) / duration <= MAX_JOINT_VELOCITY + 1e-12)
        assert np.all(6 * np.abs(delta) / duration**2 <= 40.0 + 1e-9)


def test_dynamic_respects_velocity_limit_for_full_steps() -> None:
    sim = UR5eSim(SimConfig(mode="dynamic", substeps_per_check=1))
    with substep_velocities() as peaks:
        _random_steps(sim, amplitude=MAX_STEP_RAD, n=300, seed=0)
    assert len(peaks) > 300 * 10
    assert max(peaks) <= VELOCITY_TOL * float(np.min(MAX_JOINT_VELOCITY))


def test_dynamic_partial_steps_respect_velocity_limit() -> None:
    min_period = move_duration(np.full(NUM_JOINTS, MAX_STEP_RAD), SimConfig().max_acceleration)
    sim = UR5eSim(SimConfig(mode="dynamic", substeps_per_check=1,
                            control_period=min_period + 1e-9))
    reported = _random_steps(sim, amplitude=MAX_STEP_RAD, n=300, seed=0)
    assert max(reported) <= VELOCITY_TOL * float(np.min(MAX_JOINT_VELOCITY))


def test_dynamic_short_period_reports_unsettled() -> None:
    """A step cut short by the control period says so (settled=False), with sim_time = T."""
    min_period = move_duration(np.full(NUM_JOINTS, MAX_STEP_RAD), SimConfig().max_acceleration)
    sim = UR5eSim(SimConfig(mode="dynamic", control_period=min_period + 1e-9))
    report = sim.step(np.full(NUM_JOINTS, MAX_STEP_RAD))
    assert not report.settled
    chunk = sim.config.substeps_per_check * sim.config.timestep
    assert report.sim_time == pytest.approx(math.ceil(sim.config.control_period / chunk) * chunk)


# -- configuration -------------------------------------------------------------------------
INVALID_CONFIGS = [
    ("mode", {"mode": "bogus"}),
    ("mode", {"mode": ""}),
    ("control_period", {"control_period": 0.01}),
    ("control_period", {"control_period": float("nan")}),
    ("control_period", {"control_period": float("inf")}),
    ("timestep", {"timestep": 0.0}),
    ("timestep", {"timestep": -0.002}),
    ("timestep", {"timestep": float("nan")}),
    ("max_step", {"max_step": 0.0}),
    ("max_step", {"max_step": 1.0}),
    ("substeps_per_check", {"substeps_per_check": 0}),
    ("settle_position_tol", {"settle_position_tol": 0.0}),
    ("settle_velocity_tol", {"settle_velocity_tol": -1.0}),
    ("servo_kp", {"servo_kp": (1.0,) * 5}),
    ("servo_kp", {"servo_kp": (100.0, 100.0, 100.0, 100.0, 100.0, 0.0)}),
    ("servo_damping_ratio", {"servo_damping_ratio": 0.0}),
    ("armature", {"armature": -0.1}),
    ("position_noise_std", {"position_noise_std": -0.1}),
    ("position_noise_std", {"position_noise_std": float("nan")}),
    ("actuation_delay_s", {"actuation_delay_s": -0.01}),
    ("actuation_delay_s", {"actuation_delay_s": float("inf")}),
    ("control_period", {"actuation_delay_s": 0.3}),  # delay + a full move > 0.6 s
    ("initial_pose", {"initial_pose": (0.0, 0.0, 4.0, 0.0, 0.0, 0.0)}),
    ("initial_pose", {"initial_pose": (0.0, 0.0, 0.0, 0.0, 0.0, 7.0)}),
    ("initial_pose", {"initial_pose": (0.0,) * 5}),
    ("initial_pose", {"initial_pose": (0.0, float("nan"), 0.0, 0.0, 0.0, 0.0)}),
]


@pytest.mark.parametrize(("field", "overrides"), INVALID_CONFIGS,
                         ids=[f"{f}-{i}" for i, (f, _) in enumerate(INVALID_CONFIGS)])
def test_invalid_config_raises_naming_the_field(field: str, overrides: dict) -> None:
    config = SimConfig(**overrides)
    with pytest.raises(ValueError, match=field):
        config.validate()
    with pytest.raises(ValueError, match=field):
        UR5eSim(SimConfig(**overrides))


def test_default_config_is_valid_and_starts_at_the_paper_pose() -> None:
    SimConfig().validate()
    sim = UR5eSim()
    np.testing.assert_array_equal(sim.joint_positions, PAPER_INITIAL_POSE)
    assert sim.model.opt.timestep == SimConfig().timestep


def test_reset_refuses_poses_outside_the_limits(kinematic_sim: UR5eSim) -> None:
    kinematic_sim.reset()
    before = full_state(kinematic_sim)
    bad = np.array(PAPER_INITIAL_POSE)
    bad[2] = 3.5
    with pytest.raises(ValueError, match="outside the joint limits"):
        kinematic_sim.reset(bad)
    with pytest.raises(ContractError):
        kinematic_sim.reset(np.zeros(5))
    for a, b in zip(before, full_state(kinematic_sim), strict=True):
        np.testing.assert_array_equal(a, b)
