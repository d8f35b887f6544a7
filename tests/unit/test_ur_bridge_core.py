"""The real-arm bridge's safety logic, without ROS: config, limits, workspace, timing, gates.

Each safety parameter of ``UrBridgeConfig`` has a conservative default and a test here; the
ROS behaviour over a fake driver is in ``test_ur_bridge_node.py``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_STEP_RAD,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    ContractError,
)
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.ur_bridge_core import (
    DriverStatus,
    SafetyEnvelope,
    ScaledClock,
    UrBridgeConfig,
    Watchdog,
    arrived,
    check_joint_names,
    command_gate,
    cubic_setpoint,
    driver_topic,
    map_driver_vector,
    move_duration,
    speed_fraction,
    wall_duration,
)

PARAMS_FILE = Path(__file__).parents[2] / "src/pccl_sim_bridge/config/ur_bridge.yaml"
KIN = UR5eKinematics()
Q0 = np.array(PAPER_INITIAL_POSE)

DIP_START = np.array([0.0, -0.3, 0.4, 0.0, math.pi / 2, 0.0])
DIP_END = np.array([0.0, -0.3, 2.8, 0.0, math.pi / 2, 0.0])
"""Both ends clear the table; halfway the forearm folds the wrists ~0.2 m below it."""


def envelope(**overrides: object) -> SafetyEnvelope:
    return SafetyEnvelope(UrBridgeConfig(**overrides), KIN)


# --- config ---------------------------------------------------------------------------------
def test_defaults_are_valid_conservative_and_tighter_than_the_robot() -> None:
    cfg = UrBridgeConfig()
    cfg.validate(KIN)
    robot_lo, robot_hi = POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1]
    assert np.all(cfg.lower >= robot_lo) and np.all(cfg.upper <= robot_hi)
    assert np.all(cfg.lower > robot_lo) and np.all(cfg.upper < robot_hi)  # every joint tighter
    assert cfg.max_joint_speed <= math.pi / 4  # a quarter of the UR5e's pi rad/s or less
    assert cfg.joint_limit_policy == "clamp" and not cfg.dry_run
    assert cfg.workspace_min[2] >= cfg.table_height + cfg.min_clearance
    np.testing.assert_array_equal(cfg.initial_pose, PAPER_INITIAL_POSE)
    # a full max_step move is not cut by the watchdog
    assert cfg.watchdog_timeout_s > cfg.full_step_duration()


def test_the_params_file_holds_exactly_the_defaults() -> None:
    data = yaml.safe_load(PARAMS_FILE.read_text())
    assert list(data) == ["/**"]
    params = data["/**"]["ros__parameters"]
    defaults = UrBridgeConfig()
    fields = {f.name for f in dataclasses.fields(UrBridgeConfig)}
    assert set(params) == fields
    for name in fields:
        expected = getattr(defaults, name)
        if isinstance(expected, tuple):
            np.testing.assert_allclose(params[name], expected, rtol=0, atol=1e-15, err_msg=name)
        else:
            assert params[name] == expected, name
            assert type(params[name]) is type(expected), name


@pytest.mark.parametrize(("field", "value"), [
    ("command_interface", "servoj"),
    ("joint_limit_policy", "ignore"),
    ("driver_namespace", ""),
    ("trajectory_controller", "has space"),
    ("joint_prefix", "ur/"),
    ("joint_lower", (-7.0, -3.0, -2.0, -3.0, -3.0, -3.0)),  # beyond the robot's -2 pi
    ("joint_upper", (3.0, 0.0, 3.2, 3.0, 3.0, 3.0)),  # elbow beyond the robot's pi
    ("joint_upper", (3.0, -3.2, 2.0, 3.0, 3.0, 3.0)),  # upper below lower
    ("joint_lower", (0.0,) * 5),
    ("workspace_min", (0.0, 0.0, 2.0)),  # above workspace_max
    ("workspace_max", (1.0, 1.0)),
    ("table_height", math.nan),
    ("min_clearance", -0.01),
    ("path_check_step", 0.0),
    ("max_step", 0.6),
    ("max_joint_speed", 4.0),  # faster than the UR5e
    ("max_joint_acceleration", 0.0),
    ("watchdog_timeout_s", 1.0),  # shorter than a full step at 0.5 rad/s (1.57 s)
    ("stop_duration_s", 0.0),
    ("goal_tolerance", 0.0),
    ("settle_timeout_s", -1.0),
    ("state_timeout_s", math.inf),
    ("min_speed_scaling", 100.0),
    ("control_rate_hz", 0.0),
    ("idle_publish_hz", -1.0),
    ("initial_pose", (0.0, 0.5, 0.0, 0.0, 0.0, 0.0)),  # shoulder_lift above its upper limit
    ("initial_pose", (0.0, -0.1, 2.5, 0.0, 0.0, 0.0)),  # forearm folded under the table
])
def test_validate_names_the_bad_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        UrBridgeConfig(**{field: value}).validate(KIN)


# --- timing ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("speed", "accel"), [(0.5, 2.0), (3.0, 50.0), (0.2, 0.5)])
def test_move_duration_keeps_the_cubic_within_speed_and_acceleration(speed: float,
                                                                     accel: float) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        delta = rng.uniform(-1, 1, 6) * MAX_STEP_RAD
        duration = move_duration(delta, speed, accel)
        t = np.linspace(0.0, duration, 2001)
        s = t / duration
        velocity = np.abs(delta)[None, :] * (6 * s - 6 * s**2)[:, None] / duration
        acceleration = np.abs(delta)[None, :] * np.abs(6 - 12 * s)[:, None] / duration**2
        assert velocity.max() <= speed * (1 + 1e-9)
        assert acceleration.max() <= accel * (1 + 1e-9)
        # and it is the shortest such time: one of the two bounds is met with equality
        assert math.isclose(velocity.max(), speed, rel_tol=1e-3) or math.isclose(
            acceleration.max(), accel, rel_tol=1e-9)


def test_move_duration_floor_and_full_step() -> None:
    assert move_duration(np.zeros(6), 0.5, 2.0, min_duration=0.1) == 0.1
    cfg = UrBridgeConfig()
    assert cfg.full_step_duration() == pytest.approx(1.5 * MAX_STEP_RAD / 0.5)


def test_speed_scaling_stretches_wall_time_and_zero_means_never() -> None:
    assert speed_fraction(50.0) == 0.5
    assert speed_fraction(150.0) == 1.0 and speed_fraction(-3.0) == 0.0
    assert speed_fraction(None) == 0.0 and speed_fraction(math.nan) == 0.0
    assert wall_duration(1.2, 100.0) == pytest.approx(1.2)
    assert wall_duration(1.2, 25.0) == pytest.approx(4.8)
    assert wall_duration(1.2, 0.0) == math.inf and wall_duration(1.2, None) == math.inf


def test_scaled_clock_advances_at_the_speed_scaling_rate() -> None:
    clock = ScaledClock(1.0)
    clock.advance(1.0, 0.5)
    assert clock.fraction == pytest.approx(0.5) and not clock.overdue(0.2)
    clock.advance(10.0, 0.0)  # slider at 0: no progress however long
    assert clock.fraction == pytest.approx(0.5)
    clock.advance(1.0, 1.0)
    assert clock.fraction == 1.0 and not clock.overdue(0.6)
    clock.advance(0.6, 2.0)  # clipped to 1: elapsed 2.1 s of a 1 s move
    assert clock.overdue(1.0) and not clock.overdue(1.2)
    assert ScaledClock(0.0).fraction == 1.0
    with pytest.raises(ValueError):
        ScaledClock(math.inf)


def test_cubic_setpoint_runs_from_start_to_target_monotonically() -> None:
    start, target = np.zeros(6), np.linspace(-0.5, 0.5, 6)
    np.testing.assert_array_equal(cubic_setpoint(start, target, 0.0), start)
    np.testing.assert_allclose(cubic_setpoint(start, target, 1.0), target, atol=1e-15)
    np.testing.assert_allclose(cubic_setpoint(start, target, 0.5), target / 2, atol=1e-15)
    np.testing.assert_allclose(cubic_setpoint(start, target, 7.0), target, atol=1e-15)
    xs = [cubic_setpoint(start, target, f)[5] for f in np.linspace(0, 1, 50)]
    assert all(b >= a for a, b in itertools.pairwise(xs))


# --- the safety envelope ------------------------------------------------------------------
def test_a_step_is_cut_to_max_step_as_in_the_sim() -> None:
    env = envelope()
    plan = env.plan_step(Q0, Q0, np.array([2.0, -2.0, 0.1, 0.0, 0.0, 0.0]))
    assert plan.refused is None and plan.step_clamped and not plan.limit_clamped
    np.testing.assert_allclose(plan.target - Q0, [MAX_STEP_RAD, -MAX_STEP_RAD, 0.1, 0, 0, 0])
    assert "clamped" in plan.notes[0]
    env = envelope(max_step=0.1)
    plan = env.plan_step(Q0, Q0, np.full(6, 0.3))
    np.testing.assert_allclose(plan.target - Q0, np.full(6, 0.1))


def test_a_target_beyond_the_tighter_limits_is_clamped_onto_them() -> None:
    env = envelope()
    start = Q0.copy()
    start[0] = -3.0  # shoulder_pan near its -pi limit (the robot's is -2 pi)
    plan = env.plan_step(start, start, np.array([-0.3, 0, 0, 0, 0, 0]))
    assert plan.refused is None and plan.limit_clamped
    assert plan.target[0] == -math.pi  # the bridge's limit, not the robot's -2 pi
    assert "shoulder_pan_joint" in plan.notes[-1] and "clamped" in plan.notes[-1]
    np.testing.assert_array_equal(plan.target[1:], start[1:])


def test_refuse_policy_refuses_a_target_beyond_the_limits() -> None:
    env = envelope(joint_limit_policy="refuse")
    start = Q0.copy()
    start[0] = -3.0
    plan = env.plan_step(start, start, np.array([-0.3, 0, 0, 0, 0, 0]))
    assert plan.target is None
    assert "shoulder_pan_joint" in plan.refused and "joint limits" in plan.refused
    assert env.plan_step(start, start, np.array([0.1, 0, 0, 0, 0, 0])).refused is None


def test_a_target_leaving_the_workspace_box_is_refused_not_clamped() -> None:
    z0 = KIN.fk(Q0).position[2]
    env = envelope(workspace_max=(0.95, 0.95, z0 + 0.01))
    up = np.array([0, 0, 0, -0.3, 0, 0])  # wrist_1 back: tool0 rises 3.4 cm
    assert KIN.fk(Q0 + up).position[2] > z0 + 0.01
    plan = env.plan_step(Q0, Q0, up)
    assert plan.target is None and "workspace box" in plan.refused and "z=" in plan.refused
    # a step the other way stays in and goes through
    assert env.plan_step(Q0, Q0, -up).refused is None


def test_the_whole_path_is_checked_not_only_its_ends() -> None:
    env = envelope(workspace_min=(-0.95, -0.95, -1.0))  # isolate the table check
    assert env.pose_violation(DIP_START) is None and env.pose_violation(DIP_END) is None
    assert env.pose_violation((DIP_START + DIP_END) / 2) is not None
    reason = env.path_violation(DIP_START, DIP_END)
    assert reason is not None and "table" in reason and "% of the way" in reason
    # the same move with a coarse check step would jump over the dip: the step matters
    coarse = envelope(workspace_min=(-0.95, -0.95, -1.0), path_check_step=10.0)
    assert coarse.path_violation(DIP_START, DIP_END) is None


def test_table_clearance_and_height_are_parameters() -> None:
    q = np.array([0.0, -0.3, 0.4, 0.0, math.pi / 2, 0.0])  # wrists ~0.14 m above the table
    low = KIN.frame_heights(q).min()
    assert envelope().pose_violation(q) is None
    reason = envelope(min_clearance=low + 0.01).pose_violation(q)
    assert reason is not None and "table" in reason
    reason = envelope(table_height=low - 0.04, workspace_min=(-0.95, -0.95, 0.5),
                      workspace_max=(0.95, 0.95, 1.2)).pose_violation(q)
    assert "workspace box" in reason


def test_reset_path_is_checked() -> None:
    env = envelope(workspace_min=(-0.95, -0.95, -1.0), initial_pose=tuple(DIP_END))
    assert env.plan_reset(DIP_START) is not None
    assert envelope().plan_reset(np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])) is None


def test_plan_step_refuses_malformed_increments() -> None:
    env = envelope()
    with pytest.raises(ContractError):
        env.plan_step(Q0, Q0, np.array([0.0, math.nan, 0, 0, 0, 0]))
    with pytest.raises(ContractError):
        env.plan_step(Q0, Q0, np.zeros(5))


def test_path_start_is_the_measured_position_and_target_the_base_plus_increment() -> None:
    env = envelope()
    base = Q0 + 0.001
    plan = env.plan_step(base, Q0, np.full(6, 0.1))
    np.testing.assert_allclose(plan.target, base + 0.1)
    by_speed, by_accel = 1.5 * 0.101 / 0.5, math.sqrt(6 * 0.101 / 2.0)
    assert env.duration(Q0, plan.target) == pytest.approx(max(by_speed, by_accel))


# --- gates, arrival, watchdog -------------------------------------------------------------
def _ready_status(now: float) -> DriverStatus:
    return DriverStatus(program_running=True, speed_scaling=100.0, speed_scaling_time=now,
                        joint_state_time=now)


@pytest.mark.parametrize(("change", "expect"), [
    ({"joint_state_time": -math.inf}, "no joint_states"),
    ({"joint_state_time": 9.0}, "stale"),
    ({"program_running": None}, "robot_program_running"),
    ({"program_running": False}, "robot_program_running is false"),
    ({"speed_scaling": None}, "no speed scaling"),
    ({"speed_scaling_time": 8.5}, "speed scaling is stale"),
    ({"speed_scaling": 0.0}, "speed scaling is 0.0 %"),
    ({"speed_scaling": 0.5}, "speed scaling is 0.5 %"),
])
def test_command_gate_refuses_with_the_reason(change: dict, expect: str) -> None:
    cfg = UrBridgeConfig()
    now = 10.0
    assert command_gate(_ready_status(now), now, cfg) is None
    status = dataclasses.replace(_ready_status(now), **change)
    reason = command_gate(status, now, cfg)
    assert reason is not None and expect in reason


def test_command_gate_details() -> None:
    now = 10.0
    status = dataclasses.replace(_ready_status(now), speed_scaling=0.0, program_running=False)
    # dry run: nothing moves, only a fresh joint state is needed
    assert command_gate(status, now, UrBridgeConfig(), need_motion=False) is None
    stale = dataclasses.replace(status, joint_state_time=0.0)
    assert "stale" in command_gate(stale, now, UrBridgeConfig(), need_motion=False)
    # min_speed_scaling 0 still refuses 0 %, and 0.1 % passes
    cfg = UrBridgeConfig(min_speed_scaling=0.0)
    assert command_gate(dataclasses.replace(_ready_status(now), speed_scaling=0.0), now, cfg)
    assert command_gate(dataclasses.replace(_ready_status(now), speed_scaling=0.1), now,
                        cfg) is None
    # speed_scaling_timeout_s 0: the last value counts however old
    old = dataclasses.replace(_ready_status(now), speed_scaling_time=-100.0)
    assert command_gate(old, now, UrBridgeConfig(speed_scaling_timeout_s=0.0)) is None


def test_arrival_needs_position_and_if_known_velocity() -> None:
    cfg = UrBridgeConfig()
    target = Q0.copy()
    assert arrived(Q0 + 0.0019, target, None, cfg)
    assert not arrived(Q0 + np.array([0, 0, 0, 0, 0, 0.0021]), target, None, cfg)
    assert arrived(Q0, target, np.full(6, 0.019), cfg)
    assert not arrived(Q0, target, np.array([0, 0, 0.03, 0, 0, 0]), cfg)


def test_watchdog_expires_after_silence_and_feeding_resets_it() -> None:
    dog = Watchdog(2.0, now=0.0)
    assert not dog.expired(1.9)
    assert dog.expired(2.1) and dog.silent_for(2.1) == pytest.approx(2.1)
    dog.feed(2.1)
    assert not dog.expired(4.0) and dog.expired(4.2)


# --- names --------------------------------------------------------------------------------
def test_joint_names_must_be_exactly_the_six_ur_joints() -> None:
    assert check_joint_names(list(JOINT_NAMES)) is None
    assert check_joint_names(list(reversed(JOINT_NAMES))) is None
    assert check_joint_names([f"ur_{n}" for n in JOINT_NAMES], "ur_") is None
    for bad in ([f"joint_{i}" for i in range(1, 7)], list(JOINT_NAMES[:5]),
                [*JOINT_NAMES, "gripper_joint"], [*JOINT_NAMES[:5], JOINT_NAMES[0]],
                [f"ur_{n}" for n in JOINT_NAMES]):
        reason = check_joint_names(bad)
        assert reason is not None and "not a UR arm" in reason, bad


def test_driver_vectors_are_mapped_by_name() -> None:
    names = ["ur_" + n for n in reversed(JOINT_NAMES)]
    values = [6.0, 5.0, 4.0, 3.0, 2.0, 1.0]
    np.testing.assert_array_equal(map_driver_vector(names, values, "ur_", "x"),
                                  [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert map_driver_vector(names, [], "ur_", "x") is None
    with pytest.raises(ContractError):
        map_driver_vector(names, values[:5], "ur_", "x")
    with pytest.raises(ContractError):
        map_driver_vector(names, values, "", "x")


def test_driver_topic_names() -> None:
    assert driver_topic("/", "joint_states") == "/joint_states"
    assert driver_topic("", "a/b") == "/a/b"
    assert driver_topic("/ur/", "scaled_joint_trajectory_controller/joint_trajectory") == \
        "/ur/scaled_joint_trajectory_controller/joint_trajectory"
    assert driver_topic("/ur", "/joint_states") == "/joint_states"
