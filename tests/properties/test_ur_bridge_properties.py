"""Untrusted input thrown at the real-arm bridge: refused cleanly, never moving, still serving.

Hypothesis builds the input; the code under test is the bridge's own:

- the ROS-free core (``ur_bridge_core``): ``SafetyEnvelope.plan_step`` / ``plan_reset`` with
  NaN, inf, huge and wrong-length increments, states at and near the joint limits, the
  workspace box and the table; ``command_gate`` with the program stopped, speed scaling 0 or
  low, and missing or stale driver state; ``map_driver_vector`` / ``check_joint_names`` with
  wrong, missing, duplicate or prefixed names, wrong lengths and NaN;
- the node's handlers (``UrBridgeNode._on_increment``, ``_on_reset``, ``_on_driver_joints``,
  ``_on_program_running``, ``_on_speed_scaling``), called in process on a real node (its own
  ROS domain from ``ros_domain``; nothing is spun, nothing starts a process). Its publishers
  are the real ones, with each ``publish`` recorded: a trajectory to the driver is "motion".

For every bad input: a refusal (ContractError, a StepPlan with ``refused``, a gate reason, a
DiagnosticStatus with ``moved=false``, a ``success=false`` reset), no trajectory, the setpoint
unchanged, and a valid command afterwards goes through. For every valid input: what the bridge
sends lies inside the joint limits and within one ``max_step`` of where the arm is, and the
workspace verdict agrees with an independent FK (``ur_analytic_ik``, UR's DH) on the poses the
bridge promises to check.

Case counts: each property runs ``max_examples`` generated cases (the numbers in the settings
below; the totals are in ``CASES_PER_TEST``) and asserts that it ran them and that every branch
(accepted, each kind of refusal, clamping) was actually exercised. ``pytest -s`` prints them.

Three bugs these properties found are fixed; the tests at the end keep them fixed (an arm
outside the limits, a step after the arm was moved without a command, implausible readings).
"""

from __future__ import annotations

import math
import os
from collections import Counter

import numpy as np
import pytest
import rclpy
import ur_analytic_ik
from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_STEP_RAD,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    ContractError,
)
from pccl_msgs_py.conversions import ns_to_stamp
from pccl_msgs_py.wire import decode_joint_state
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.ur_bridge_core import (
    DriverStatus,
    SafetyEnvelope,
    UrBridgeConfig,
    check_joint_names,
    command_gate,
    map_driver_vector,
)
from pccl_sim_bridge.ur_bridge_node import UrBridgeNode

KIN = UR5eKinematics()
Q0 = np.array(PAPER_INITIAL_POSE)
DEFAULT = UrBridgeConfig()
LOWER, UPPER = DEFAULT.lower, DEFAULT.upper
TOL = DEFAULT.goal_tolerance
EDGE = 1e-9
"""Poses this close (m) to a face of the box or to the table floor are "on the edge": two FK
implementations may disagree about them, so neither verdict is held against the bridge."""

CASES_PER_TEST = {
    "test_malformed_increments_raise_and_the_envelope_keeps_serving": 300,
    "test_valid_steps_stay_in_the_limits_and_within_one_step": 400,
    "test_workspace_box_and_table_refuse_exactly_the_unsafe_paths": 300,
    "test_reset_path_is_refused_exactly_when_unsafe": 150,
    "test_command_gate_refuses_unless_running_scaled_and_fresh": 300,
    "test_driver_vectors_are_mapped_by_name_or_refused": 300,
    "test_node_refuses_bad_commands_without_motion_and_keeps_serving": 150,
    "test_node_gates_commands_on_program_running_and_speed_scaling": 100,
    "test_node_ignores_malformed_driver_joint_states": 100,
}
"""Generated cases per property (max_examples): 2100 in all."""


def prop_settings(test_name: str):
    return settings(max_examples=CASES_PER_TEST[test_name], deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def check_ran(test_name: str, counts: Counter, required: tuple[str, ...]) -> None:
    """Each property ran (about) its cases and hit every branch in ``required``."""
    print(f"\n{test_name}: {counts['tried']} cases, {dict(counts)}")
    assert counts["tried"] >= CASES_PER_TEST[test_name] // 2, counts
    missing = [k for k in required if counts[k] == 0]
    assert not missing, f"never exercised: {missing} ({dict(counts)})"


# --- strategies -------------------------------------------------------------------------------
BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE_FLOATS = st.sampled_from([1e300, -1e300, 1.7e308, -1.7e308, 1e9, -1e9])
ANY_FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), BAD_FLOATS, HUGE_FLOATS,
                       st.floats(-1.0, 1.0))


def near_limit_joint(i: int) -> st.SearchStrategy[float]:
    """A joint value inside the bridge's limits, often at or within 0.05 rad of one."""
    lo, hi = float(LOWER[i]), float(UPPER[i])
    return st.one_of(st.floats(lo, hi), st.sampled_from([lo, hi]),
                     st.floats(lo, lo + 0.05), st.floats(hi - 0.05, hi))


NEAR_LIMIT_POSE = st.tuples(*(near_limit_joint(i) for i in range(NUM_JOINTS))).map(np.array)
INCREMENT_VALUE = st.one_of(
    st.floats(-MAX_STEP_RAD, MAX_STEP_RAD),
    st.floats(-3.0, 3.0),
    HUGE_FLOATS,
    st.sampled_from([0.0, MAX_STEP_RAD, -MAX_STEP_RAD, MAX_STEP_RAD + 1e-9,
                     -MAX_STEP_RAD - 1e-9]),
)
VALID_INCREMENT = st.tuples(*([INCREMENT_VALUE] * NUM_JOINTS)).map(np.array)
UNIFORM_DIRECTION = st.integers(0, 2**32 - 1).map(
    lambda seed: np.random.default_rng(seed).uniform(-1.0, 1.0, NUM_JOINTS))
"""Uniform in [-1, 1]^6 (hypothesis' own floats favour 0 and the bounds: too few real moves)."""

PERMUTED_NAMES = st.permutations(list(JOINT_NAMES))
NAME_POOL = [*JOINT_NAMES, "ur_shoulder_pan_joint", "elbow", "", "wrist_4_joint",
             "gripper_joint", "SHOULDER_PAN_JOINT"]
NAMES = st.one_of(
    PERMUTED_NAMES,
    PERMUTED_NAMES.map(lambda p: [*p[:5], p[0]]),  # a duplicate, one missing
    PERMUTED_NAMES.map(lambda p: list(p[:5])),  # one missing
    PERMUTED_NAMES.map(lambda p: [*p, "gripper_joint"]),  # an extra joint
    st.lists(st.sampled_from(NAME_POOL), max_size=8),  # unknown, prefixed, empty, repeated
)


def is_permutation(names) -> bool:
    return len(names) == NUM_JOINTS and sorted(names) == sorted(JOINT_NAMES)


def all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def by_name(names, values) -> np.ndarray:
    """The oracle for mapping by name (JOINT_NAMES order), written independently."""
    return np.array([values[list(names).index(n)] for n in JOINT_NAMES], dtype=np.float64)


# --- an independent workspace check -----------------------------------------------------------
def tool0_position(q: np.ndarray) -> np.ndarray:
    """tool0 in base_link by UR's DH (``ur_analytic_ik``; its ``base`` is base_link turned
    by pi about z)."""
    t = np.asarray(ur_analytic_ik.ur5e.forward_kinematics(*[float(v) for v in q]))
    return np.array([-t[0, 3], -t[1, 3], t[2, 3]])


def pose_margin(q: np.ndarray, cfg: UrBridgeConfig) -> float:
    """Signed distance (m) of the pose from breaking the box or the table clearance (< 0:
    broken): tool0 to each face of the box, forearm, wrists and tool0 to the floor."""
    p = tool0_position(q)
    floor = cfg.table_height + cfg.min_clearance
    return float(min(np.min(p - np.asarray(cfg.workspace_min)),
                     np.min(np.asarray(cfg.workspace_max) - p),
                     np.min(KIN.frame_heights(q) - floor)))


def checked_poses(start: np.ndarray, target: np.ndarray, step: float) -> list[np.ndarray]:
    """The poses the envelope promises to check: along the joint-space line, no more than
    ``step`` rad apart on any joint, the target included, the start not."""
    span = float(np.max(np.abs(target - start)))
    n = max(1, math.ceil(span / step - 1e-12))
    return [start + (target - start) * (k / n) for k in range(1, n + 1)]


def path_verdict(start: np.ndarray, target: np.ndarray, cfg: UrBridgeConfig) -> str:
    """'safe' (every checked pose clearly inside), 'unsafe' (one clearly outside) or 'edge'."""
    margins = [pose_margin(q, cfg) for q in checked_poses(start, target, cfg.path_check_step)]
    if min(margins) > EDGE:
        return "safe"
    return "unsafe" if min(margins) < -EDGE else "edge"


def assert_step_invariant(target: np.ndarray, base: np.ndarray, measured: np.ndarray,
                          cfg: UrBridgeConfig) -> None:
    """A produced target: inside the joint limits, one max_step from the base (the last
    target) and, the arm being within goal_tolerance of the base, from where the arm is."""
    assert target.shape == (NUM_JOINTS,) and np.all(np.isfinite(target))
    assert np.all(target >= cfg.lower) and np.all(target <= cfg.upper), target
    assert np.max(np.abs(target - base)) <= cfg.max_step + 1e-12, (target, base)
    assert np.max(np.abs(target - measured)) <= cfg.max_step + cfg.goal_tolerance + 1e-12


# --- core: increments -------------------------------------------------------------------------
def test_malformed_increments_raise_and_the_envelope_keeps_serving() -> None:
    name = "test_malformed_increments_raise_and_the_envelope_keeps_serving"
    env = SafetyEnvelope(UrBridgeConfig(), KIN)
    counts: Counter = Counter()
    bad_increment = st.one_of(
        st.lists(ANY_FLOATS, max_size=9),  # any length, NaN, inf, huge
        VALID_INCREMENT,  # six finite values, some huge: valid, cut to max_step
        st.tuples(st.integers(0, 5), BAD_FLOATS, VALID_INCREMENT).map(  # six, one non-finite
            lambda t: np.where(np.arange(6) == t[0], t[1], t[2])),
        st.sampled_from([np.zeros((2, 3)), np.zeros((6, 1)), np.zeros(0), np.float64(0.1)]),
    )

    @prop_settings(name)
    @given(increment=bad_increment, base=NEAR_LIMIT_POSE)
    def prop(increment, base) -> None:
        counts["tried"] += 1
        arr = np.asarray(increment, dtype=np.float64)
        if arr.shape == (NUM_JOINTS,) and np.all(np.isfinite(arr)):
            counts["valid"] += 1  # huge but finite: cut to max_step
            plan = env.plan_step(base, base, arr)
            if plan.target is not None:
                assert_step_invariant(plan.target, base, base, env.config)
                assert plan.step_clamped == bool(np.any(np.abs(arr) > env.config.max_step))
        else:
            counts["malformed"] += 1
            with pytest.raises(ContractError, match="joint increment"):
                env.plan_step(base, base, increment)
        # ... and the next valid command is served: a zero increment from a pose the arm is
        # known to hold safely goes through unchanged.
        plan = env.plan_step(Q0, Q0, np.zeros(NUM_JOINTS))
        assert plan.refused is None
        np.testing.assert_array_equal(plan.target, Q0)

    prop()
    check_ran(name, counts, ("malformed", "valid"))


def test_valid_steps_stay_in_the_limits_and_within_one_step() -> None:
    name = "test_valid_steps_stay_in_the_limits_and_within_one_step"
    envs = {policy: SafetyEnvelope(UrBridgeConfig(joint_limit_policy=policy), KIN)
            for policy in ("clamp", "refuse")}
    counts: Counter = Counter()
    noise = st.one_of(st.just(np.zeros(NUM_JOINTS)),
                      st.tuples(*([st.floats(-TOL, TOL)] * NUM_JOINTS)).map(np.array))

    @prop_settings(name)
    @given(base=NEAR_LIMIT_POSE, noise=noise, increment=VALID_INCREMENT,
           policy=st.sampled_from(["clamp", "refuse"]))
    def prop(base, noise, increment, policy) -> None:
        counts["tried"] += 1
        env = envs[policy]
        cfg = env.config
        measured = base + noise  # the arm arrived within goal_tolerance of the last target
        plan = env.plan_step(base, measured, increment)
        cut = np.clip(increment, -cfg.max_step, cfg.max_step)
        raw = base + cut
        outside = [i for i in range(NUM_JOINTS) if not LOWER[i] <= raw[i] <= UPPER[i]]
        assert plan.step_clamped == bool(np.any(np.abs(increment) > cfg.max_step))
        assert plan.limit_clamped == bool(outside)
        if plan.step_clamped:
            counts["step_clamped"] += 1
            assert any("per-step maximum" in n for n in plan.notes), plan.notes
        if outside and policy == "refuse":
            counts["refused_limits"] += 1
            assert plan.target is None and "joint limits" in plan.refused
            assert all(JOINT_NAMES[i] in plan.refused for i in outside), plan.refused
            return
        expected = np.clip(raw, LOWER, UPPER)
        verdict = path_verdict(measured, expected, cfg)
        if plan.refused is not None:
            counts["refused_workspace"] += 1
            assert plan.target is None
            assert "workspace box" in plan.refused or "table" in plan.refused, plan.refused
            assert verdict != "safe", (plan.refused, measured, expected)
            return
        counts["accepted"] += 1
        counts["limit_clamped"] += bool(outside)
        if outside:
            note = plan.notes[-1]
            assert "clamped" in note and all(JOINT_NAMES[i] in note for i in outside), note
        np.testing.assert_array_equal(plan.target, expected)
        assert_step_invariant(plan.target, base, measured, cfg)
        assert verdict != "unsafe", (measured, plan.target)

    prop()
    check_ran(name, counts, ("accepted", "refused_workspace", "refused_limits", "limit_clamped",
                             "step_clamped"))


# --- core: workspace box, table, reset --------------------------------------------------------
def box_around(q: np.ndarray, mode: str, margins: np.ndarray, floor_margin: float
               ) -> UrBridgeConfig:
    """A valid config whose box / table floor pass ``margins`` / ``floor_margin`` (m) from the
    pose ``q`` (its initial pose): tight box ('box'), tight table ('table') or both."""
    p = KIN.fk(q).position
    loose = np.full(3, 2.0)
    lo = p - (margins[:3] if mode != "table" else loose)
    hi = p + (margins[3:] if mode != "table" else loose)
    table = float(np.min(KIN.frame_heights(q))) - DEFAULT.min_clearance - (
        floor_margin if mode != "box" else 1.0)
    return UrBridgeConfig(workspace_min=tuple(lo), workspace_max=tuple(hi), table_height=table,
                          initial_pose=tuple(float(v) for v in q))


def test_workspace_box_and_table_refuse_exactly_the_unsafe_paths() -> None:
    name = "test_workspace_box_and_table_refuse_exactly_the_unsafe_paths"
    counts: Counter = Counter()
    small = st.one_of(
        st.tuples(*([st.floats(-MAX_STEP_RAD, MAX_STEP_RAD)] * NUM_JOINTS)).map(np.array),
        UNIFORM_DIRECTION.map(lambda d: d * MAX_STEP_RAD))
    case = st.one_of(
        st.tuples(st.sampled_from(["box", "table", "both"]), small,
                  st.sampled_from([0.0, 0.02, 0.2, 1.0])),
        # a full random step with the table just under the arm: often a dip below it
        st.tuples(st.just("table"), UNIFORM_DIRECTION.map(lambda d: d * MAX_STEP_RAD),
                  st.just(1.0)))

    @prop_settings(name)
    @given(base=NEAR_LIMIT_POSE, case=case,
           margins=st.tuples(*([st.floats(1e-6, 0.08)] * 6)).map(np.array),
           floor_margin=st.floats(1e-6, 0.02))
    def prop(base, case, margins, floor_margin) -> None:
        mode, increment, k = case
        counts["tried"] += 1
        cfg = box_around(base, mode, margins, floor_margin)
        env = SafetyEnvelope(cfg, KIN)  # validates it: the base is a safe initial pose
        plan = env.plan_step(base, base, increment * k)
        expected = np.clip(base + increment * k, LOWER, UPPER)
        verdict = path_verdict(base, expected, cfg)
        if plan.refused is None:
            counts["accepted"] += 1
            np.testing.assert_array_equal(plan.target, expected)
            assert_step_invariant(plan.target, base, base, cfg)
            assert verdict != "unsafe", (mode, base, plan.target)
        else:
            assert plan.target is None
            if "workspace box" in plan.refused:
                counts["refused_box"] += 1
                assert any(f"{axis}=" in plan.refused for axis in "xyz"), plan.refused
            else:
                counts["refused_table"] += 1
                assert "table clearance" in plan.refused, plan.refused
            assert verdict != "safe", (plan.refused, base, expected)
        # A refusal leaves nothing behind: holding the (safe) pose is still accepted.
        hold = env.plan_step(base, base, np.zeros(NUM_JOINTS))
        assert hold.refused is None
        np.testing.assert_array_equal(hold.target, base)

    prop()
    check_ran(name, counts, ("accepted", "refused_box", "refused_table"))


def test_reset_path_is_refused_exactly_when_unsafe() -> None:
    name = "test_reset_path_is_refused_exactly_when_unsafe"
    env = SafetyEnvelope(UrBridgeConfig(), KIN)
    counts: Counter = Counter()
    near_q0 = st.tuples(*([st.floats(-0.8, 0.8)] * NUM_JOINTS)).map(lambda d: Q0 + np.array(d))

    @prop_settings(name)
    @given(measured=st.one_of(NEAR_LIMIT_POSE, near_q0))
    def prop(measured) -> None:
        counts["tried"] += 1
        reason = env.plan_reset(measured)
        verdict = path_verdict(measured, Q0, env.config)
        if reason is None:
            counts["allowed"] += 1
            assert verdict != "unsafe", measured
        else:
            counts["refused"] += 1
            assert "workspace box" in reason or "table" in reason, reason
            assert verdict != "safe", (reason, measured)

    prop()
    check_ran(name, counts, ("allowed", "refused"))


# --- core: the driver's state -----------------------------------------------------------------
GATE_FIELDS = ("program", "scaling", "state_age", "scaling_age")


@st.composite
def driver_situation(draw) -> dict:
    """What the driver last said, with 0-2 of the gate's conditions broken (mostly one, so
    each one alone is tried often); ages are seconds before 'now'."""
    min_scaling = draw(st.sampled_from([0.0, 1.0, 10.0, 99.0]))
    timeout = draw(st.sampled_from([0.0, 1.0, 1.0]))
    n_broken = draw(st.sampled_from([0, 1, 1, 1, 1, 2]))
    broken = draw(st.permutations(GATE_FIELDS))[:n_broken]
    program = draw(st.sampled_from([None, False])) if "program" in broken else True
    scaling_fault = draw(st.sampled_from(["missing", "nonpositive", "low"]))
    if "scaling" not in broken:
        scaling = draw(st.one_of(st.sampled_from([100.0, 1e300, max(min_scaling, 0.1)]),
                                 st.floats(max(min_scaling, 0.1), 150.0)))
    elif scaling_fault == "missing":
        scaling = None
    elif scaling_fault == "nonpositive" or min_scaling == 0.0:
        scaling = draw(st.one_of(st.sampled_from([0.0, -0.0, -5.0, -1e300]),
                                 st.floats(-10.0, 0.0)))
    else:  # above 0, below min_speed_scaling
        scaling = draw(st.floats(0.0, min_scaling, exclude_min=True, exclude_max=True))
    if "state_age" in broken:
        state_age = draw(st.one_of(st.just(math.inf), st.floats(0.51, 10.0)))
    else:
        state_age = draw(st.one_of(st.just(0.0), st.floats(0.0, DEFAULT.state_timeout_s)))
    if "scaling_age" in broken:
        scaling_age = draw(st.one_of(st.just(math.inf), st.floats(1.01, 10.0)))
    else:
        scaling_age = draw(st.one_of(st.just(0.0), st.floats(0.0, 1.0)))
    return {"program": program, "scaling": scaling, "state_age": state_age,
            "scaling_age": scaling_age, "min_scaling": min_scaling, "timeout": timeout,
            "need_motion": draw(st.sampled_from([True] * 7 + [False]))}


def test_command_gate_refuses_unless_running_scaled_and_fresh() -> None:
    name = "test_command_gate_refuses_unless_running_scaled_and_fresh"
    counts: Counter = Counter()
    now = 1000.0

    @prop_settings(name)
    @given(situation=driver_situation())
    def prop(situation) -> None:
        counts["tried"] += 1
        program, scaling = situation["program"], situation["scaling"]
        min_scaling, timeout = situation["min_scaling"], situation["timeout"]
        cfg = UrBridgeConfig(min_speed_scaling=min_scaling, speed_scaling_timeout_s=timeout)
        status = DriverStatus(program_running=program, speed_scaling=scaling,
                              speed_scaling_time=now - situation["scaling_age"],
                              joint_state_time=now - situation["state_age"])
        need_motion = situation["need_motion"]
        reason = command_gate(status, now, cfg, need_motion=need_motion)
        state_age = now - status.joint_state_time  # as the gate sees them (rounded)
        scaling_age = now - status.speed_scaling_time
        # The documented rule: each failing condition, with words its reason must contain.
        failing = {}
        if state_age == math.inf:
            failing["state_age"] = "no joint_states"
        elif state_age > cfg.state_timeout_s:
            failing["state_age"] = "joint_states is stale"
        if need_motion:
            if program is not True:
                failing["program"] = "robot_program_running"
            if scaling is None:
                failing["scaling_missing"] = "no speed scaling"
            else:
                if timeout > 0 and scaling_age > timeout:
                    failing["scaling_age"] = "speed scaling is stale"
                if scaling <= 0.0:
                    failing["scaling_nonpositive"] = f"speed scaling is {scaling:.1f} %"
                elif scaling < min_scaling:
                    failing["scaling_low"] = f"speed scaling is {scaling:.1f} %"
        if not failing:
            counts["allowed"] += 1
            assert reason is None, (reason, situation)
            return
        counts["refused"] += 1
        if len(failing) == 1:  # one condition alone must be enough to refuse
            counts[f"refused_{next(iter(failing))}_alone"] += 1
        assert isinstance(reason, str) and reason, (failing, situation)
        assert any(words in reason for words in failing.values()), (reason, failing)

    prop()
    check_ran(name, counts, ("allowed", *(f"refused_{f}_alone" for f in (
        "program", "scaling_missing", "scaling_nonpositive", "scaling_low", "state_age",
        "scaling_age"))))


def test_driver_vectors_are_mapped_by_name_or_refused() -> None:
    name = "test_driver_vectors_are_mapped_by_name_or_refused"
    counts: Counter = Counter()

    @prop_settings(name)
    @given(names=NAMES, prefix=st.sampled_from(["", "ur_"]),
           values=st.one_of(st.lists(st.floats(-7.0, 7.0), min_size=6, max_size=6),
                            st.lists(ANY_FLOATS, max_size=8)))
    def prop(names, prefix, values) -> None:
        counts["tried"] += 1
        sent = [prefix + n for n in names]  # as a driver with that tf_prefix names them
        stripped = list(names)
        names_ok = is_permutation(stripped)
        assert (check_joint_names(sent, prefix) is None) == names_ok
        if not values:
            counts["empty"] += 1
            assert map_driver_vector(sent, values, prefix, "joint_states") is None
            return
        if names_ok and len(values) == NUM_JOINTS and all_finite(values):
            counts["mapped"] += 1
            result = map_driver_vector(sent, values, prefix, "joint_states")
            np.testing.assert_array_equal(result, by_name(stripped, values))
        else:
            counts["refused"] += 1
            with pytest.raises(ContractError, match="joint_states"):
                map_driver_vector(sent, values, prefix, "joint_states")

    prop()
    check_ran(name, counts, ("mapped", "refused", "empty"))


# --- the node's handlers, in process ----------------------------------------------------------
class Bridge:
    """A real UrBridgeNode with its contract open; its handlers are called directly and what it
    publishes is recorded (the real publishers still publish, to nobody)."""

    def __init__(self) -> None:
        # The node takes no context: it lives in rclpy's default one (init'ed by the fixture).
        self.node = UrBridgeNode(namespace=f"/pccl_prop_{os.getpid()}")
        self.node._open_contract()
        self.trajectories = self._record(self.node._command_pub)
        self.statuses = self._record(self.node._status_pub)
        self.answers = self._record(self.node._joint_pub)
        self.cfg = self.node.config
        self.env = SafetyEnvelope(self.cfg, KIN)
        self.driver_joints(Q0)
        self.ready()

    @staticmethod
    def _record(publisher) -> list:
        sent: list = []
        publish = publisher.publish

        def record(msg) -> None:
            sent.append(msg)
            publish(msg)

        publisher.publish = record
        return sent

    # the driver's side
    def driver_joints(self, position, names=JOINT_NAMES, velocity=(), effort=()) -> None:
        msg = JointState()
        msg.name = list(names)
        msg.position = [float(v) for v in position]
        msg.velocity = [float(v) for v in velocity]
        msg.effort = [float(v) for v in effort]
        self.node._on_driver_joints(msg)

    def ready(self) -> None:
        """Program running, speed scaling 100 %, a fresh joint state where the arm is."""
        self.node._on_program_running(Bool(data=True))
        self.node._on_speed_scaling(Float64(data=100.0))
        self.driver_joints(self.node._measured.position)

    def arrive(self) -> None:
        """The arm reaches the pending move's target (at rest)."""
        if self.node._motion is not None:
            self.driver_joints(self.node._motion.target)

    # the agent's side
    def send(self, names, values, stamp: Time) -> None:
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(names)
        msg.position = [float(v) for v in values]
        self.node._on_increment(serialize_message(msg))  # as the raw subscription hands it

    def base(self) -> np.ndarray:
        """The documented base of the next step: the last reached target while the arm is
        within goal_tolerance of it, else where the arm is."""
        n = self.node
        if n._setpoint is None or np.max(np.abs(n._measured.position - n._setpoint)) > TOL:
            return n._measured.position.copy()
        return n._setpoint.copy()

    def snapshot(self) -> tuple:
        n = self.node
        setpoint = None if n._setpoint is None else n._setpoint.copy()
        return (len(self.trajectories), len(self.statuses), len(self.answers), setpoint,
                n._last_stamp_ns, n._motion)

    def assert_refused(self, before: tuple, stamp_ns: int | None, expect: str) -> None:
        """One refusal status naming ``expect`` (moved=false); nothing sent, nothing changed."""
        n_traj, n_status, n_answers, setpoint, last, motion = before
        n = self.node
        assert len(self.trajectories) == n_traj, "a refused command reached the driver"
        assert len(self.answers) == n_answers, "a refused command was answered"
        assert n._motion is motion and n._last_stamp_ns == last
        if setpoint is None:
            assert n._setpoint is None
        else:
            np.testing.assert_array_equal(n._setpoint, setpoint)
        assert len(self.statuses) == n_status + 1
        status = self.statuses[-1]
        values = {kv.key: kv.value for kv in status.values}
        assert "refused" in status.message and expect in status.message, status.message
        assert values["moved"] == "false", values
        if stamp_ns is not None:
            assert values["stamp_ns"] == str(stamp_ns), values

    def assert_sent(self, before: tuple, target: np.ndarray, base: np.ndarray) -> None:
        """Exactly one trajectory, to ``target``, inside the limits, one step from the arm."""
        assert len(self.trajectories) == before[0] + 1
        msg = self.trajectories[-1]
        assert list(msg.joint_names) == [self.cfg.joint_prefix + j for j in JOINT_NAMES]
        assert len(msg.points) == 1
        point = msg.points[0]
        positions = np.array(point.positions)
        np.testing.assert_array_equal(positions, target)
        np.testing.assert_array_equal(point.velocities, np.zeros(NUM_JOINTS))
        duration = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        assert duration >= self.cfg.min_move_duration - 1e-9
        assert_step_invariant(positions, base, self.node._measured.position, self.cfg)

    def serve_one(self) -> None:
        """The bridge still serves: a valid command is sent, reached and answered."""
        self.ready()
        before, base = self.snapshot(), self.base()
        stamp_ns = self.node._last_stamp_ns + 1
        self.send(JOINT_NAMES, np.zeros(NUM_JOINTS), ns_to_stamp(stamp_ns))
        self.assert_sent(before, base, base)
        self.arrive()
        assert self.node._motion is None and self.node._last_stamp_ns == stamp_ns
        assert decode_joint_state(self.answers[-1]).stamp_ns == stamp_ns
        np.testing.assert_array_equal(self.node._setpoint, base)

    def close(self) -> None:
        self.node.destroy_node()


@pytest.fixture
def bridge(ros_domain):
    """A Bridge on this test's own ROS domain; the default context is shut down after."""
    rclpy.init(args=["test_ur_bridge_properties", "--ros-args", "--log-level", "fatal"])
    try:
        bridge = Bridge()
        try:
            yield bridge
        finally:
            bridge.close()
    finally:
        rclpy.try_shutdown()


GOOD_COMMAND_VALUES = st.lists(
    st.one_of(st.floats(-0.1, 0.1), HUGE_FLOATS,
              st.sampled_from([0.0, MAX_STEP_RAD, -MAX_STEP_RAD])), min_size=6, max_size=6)
COMMAND_VALUES = st.one_of(
    GOOD_COMMAND_VALUES,
    st.lists(ANY_FLOATS, max_size=8),  # NaN, inf, empty, wrong lengths
)
STAMP = st.one_of(st.integers(1, 3), st.integers(-3, 3), st.just("negative"))
"""A command's stamp relative to the newest accepted one (<= 0: stale or repeated), or a
negative time."""


def test_node_refuses_bad_commands_without_motion_and_keeps_serving(bridge: Bridge) -> None:
    name = "test_node_refuses_bad_commands_without_motion_and_keeps_serving"
    counts: Counter = Counter()
    command = st.one_of(st.tuples(PERMUTED_NAMES, GOOD_COMMAND_VALUES, STAMP),
                        st.tuples(NAMES, COMMAND_VALUES, STAMP))

    @prop_settings(name)
    @given(commands=st.lists(command, min_size=1, max_size=4))
    def prop(commands) -> None:
        counts["tried"] += 1
        n = bridge.node
        for names, values, offset in commands:
            bridge.ready()
            if offset == "negative":
                stamp, stamp_ns = Time(sec=-2, nanosec=5), -2 * 10**9 + 5
            else:
                stamp_ns = max(0, n._last_stamp_ns + offset)
                stamp = ns_to_stamp(stamp_ns)
            before, base = bridge.snapshot(), bridge.base()
            measured = n._measured.position.copy()
            valid = is_permutation(names) and len(values) == NUM_JOINTS and all_finite(values)
            fresh = stamp_ns > n._last_stamp_ns
            plan = (bridge.env.plan_step(base, measured, by_name(names, values))
                    if valid and fresh else None)
            bridge.send(names, values, stamp)
            if not valid:
                counts["refused_malformed"] += 1
                bridge.assert_refused(before, stamp_ns, "pccl/joint_increment")
            elif not fresh:
                counts["refused_stamp"] += 1
                bridge.assert_refused(before, stamp_ns, "stale or repeated stamp")
            elif plan.refused is not None:
                counts["refused_envelope"] += 1
                bridge.assert_refused(before, stamp_ns, plan.refused)
            else:
                counts["accepted"] += 1
                bridge.assert_sent(before, plan.target, base)
                assert n._last_stamp_ns == stamp_ns
                if n._motion is not None:  # one command at a time
                    counts["busy"] += 1
                    busy_before = bridge.snapshot()
                    bridge.send(JOINT_NAMES, np.zeros(NUM_JOINTS), ns_to_stamp(stamp_ns + 1))
                    bridge.assert_refused(busy_before, stamp_ns + 1, "busy")
                bridge.arrive()
                np.testing.assert_array_equal(n._setpoint, plan.target)
                assert decode_joint_state(bridge.answers[-1]).stamp_ns == stamp_ns
        bridge.serve_one()

    prop()
    check_ran(name, counts, ("accepted", "refused_malformed", "refused_stamp", "busy"))


SCALING_VALUES = st.one_of(
    st.sampled_from([0.0, -0.0, -5.0, 0.5, math.nan, math.inf, -math.inf, 50.0, 100.0, 1e300]),
    st.floats(-10.0, 120.0))


def test_node_gates_commands_on_program_running_and_speed_scaling(bridge: Bridge) -> None:
    name = "test_node_gates_commands_on_program_running_and_speed_scaling"
    counts: Counter = Counter()
    event = st.one_of(st.tuples(st.just("program"), st.booleans()),
                      st.tuples(st.just("scaling"), SCALING_VALUES))
    increment = st.tuples(*([st.floats(-0.05, 0.05)] * NUM_JOINTS)).map(np.array)

    @prop_settings(name)
    @given(events=st.lists(event, max_size=6), increment=increment)
    def prop(events, increment) -> None:
        counts["tried"] += 1
        n = bridge.node
        bridge.ready()
        program, scaling = True, 100.0  # what the driver last said that the bridge can use
        for kind, value in events:
            if kind == "program":
                n._on_program_running(Bool(data=value))
                program = value
            else:
                n._on_speed_scaling(Float64(data=value))
                if math.isfinite(value):  # NaN and inf are not a speed scaling
                    scaling = value
        bridge.driver_joints(n._measured.position)  # the joint state stays fresh
        allowed = program and scaling > 0.0 and scaling >= bridge.cfg.min_speed_scaling
        before, base = bridge.snapshot(), bridge.base()
        stamp_ns = n._last_stamp_ns + 1
        plan = bridge.env.plan_step(base, n._measured.position, increment)
        bridge.send(JOINT_NAMES, increment, ns_to_stamp(stamp_ns))
        if not allowed:
            counts["refused_program" if not program else "refused_scaling"] += 1
            why = ("robot_program_running is false" if not program
                   else f"speed scaling is {scaling:.1f} %")
            bridge.assert_refused(before, stamp_ns, why)
            # a reset is refused alike, and sends nothing
            before = bridge.snapshot()
            response = n._on_reset(Trigger.Request(), Trigger.Response())
            assert isinstance(response, Trigger.Response) and response.success is False
            assert "refused" in response.message and why in response.message
            assert len(bridge.trajectories) == before[0] and n._motion is None
        elif plan.refused is not None:
            counts["refused_envelope"] += 1
            bridge.assert_refused(before, stamp_ns, plan.refused)
        else:
            counts["accepted"] += 1
            bridge.assert_sent(before, plan.target, base)
            bridge.arrive()
        bridge.serve_one()  # back to running at 100 %: served

    prop()
    check_ran(name, counts, ("accepted", "refused_program", "refused_scaling"))


def test_node_ignores_malformed_driver_joint_states(bridge: Bridge) -> None:
    name = "test_node_ignores_malformed_driver_joint_states"
    counts: Counter = Counter()
    good_extra = st.one_of(st.just([]),
                           st.lists(st.floats(-0.01, 0.01), min_size=6, max_size=6))
    extra = st.one_of(good_extra, st.lists(ANY_FLOATS, max_size=8))
    position = st.one_of(
        st.just("current"),
        st.tuples(st.integers(0, 5), BAD_FLOATS),  # where the arm is, one value NaN or inf
        # never a valid vector far from the arm: that is bug 2 below, not a malformed message
        st.lists(ANY_FLOATS, max_size=8).filter(lambda v: len(v) != 6 or not all_finite(v)),
    )

    message = st.one_of(
        st.tuples(PERMUTED_NAMES, st.just("current"), good_extra, good_extra),  # well-formed
        st.tuples(NAMES, position, extra, extra))

    @prop_settings(name)
    @given(message=message, offsets=st.tuples(*([st.floats(-TOL / 4, TOL / 4)] * NUM_JOINTS)))
    def prop(message, offsets) -> None:
        counts["tried"] += 1
        names, position, velocity, effort = message
        n = bridge.node
        bridge.ready()
        old, old_time = n._measured, n._status.joint_state_time
        before = bridge.snapshot()
        if not isinstance(position, list):
            # where the arm is, a little off per joint (so a mix-up by index shows), in the
            # message's name order (by index when the names are not the six joints) ...
            here = old.position + np.array(offsets)
            values = ([float(here[JOINT_NAMES.index(j)]) for j in names]
                      if is_permutation(names) else [float(v) for v in here[:len(names)]])
            if isinstance(position, tuple) and len(values) > position[0]:
                values[position[0]] = position[1]  # ... with one value NaN or inf
            position = values
        ok = (is_permutation(names) and len(position) == NUM_JOINTS and all_finite(position)
              and all(not v or (len(v) == NUM_JOINTS and all_finite(v))
                      for v in (velocity, effort)))
        bridge.driver_joints(position, names, velocity, effort)
        if ok:
            counts["accepted"] += 1
            np.testing.assert_array_equal(n._measured.position, by_name(names, position))
            for got, sent in ((n._measured.velocity, velocity), (n._measured.effort, effort)):
                if sent:
                    np.testing.assert_array_equal(got, by_name(names, sent))
                else:
                    assert got is None
            assert n._status.joint_state_time >= old_time
        else:
            counts["ignored"] += 1
            assert n._measured is old and n._status.joint_state_time == old_time
        # a driver message never moves the arm, answers or changes the setpoint
        after = bridge.snapshot()
        assert after[0] == before[0] and after[2] == before[2] and n._motion is None
        assert (after[3] is None) == (before[3] is None)
        if before[3] is not None:
            np.testing.assert_array_equal(after[3], before[3])
        bridge.serve_one()

    prop()
    check_ran(name, counts, ("accepted", "ignored"))


# --- bugs these properties found, fixed: kept as regression tests ----------------------------
def test_an_arm_outside_the_limits_never_moves_more_than_one_step() -> None:
    # shoulder_pan at -4.0 rad: inside the UR5e's +-2 pi, outside the bridge's +-pi (the node
    # itself warns that the arm can start there); the agent commands -0.3 rad, away from the
    # limit.
    env = SafetyEnvelope(UrBridgeConfig(), KIN)
    measured = Q0.copy()
    measured[0] = -4.0
    increment = np.array([-0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    plan = env.plan_step(measured, measured, increment)
    # Was: accepted with target[0] = -pi, a 0.86 rad move the other way (> max_step 0.52).
    assert plan.target is None or (
        np.max(np.abs(plan.target - measured)) <= env.config.max_step + 1e-12), plan.target
    assert plan.target is None or plan.target[0] == -4.0  # never further out
    back = env.plan_step(measured, measured, np.array([0.3, 0, 0, 0, 0, 0]))
    assert back.target is not None and back.target[0] == pytest.approx(-3.7)  # back in: ok


def test_a_step_after_the_arm_was_moved_starts_where_the_arm_is(bridge: Bridge) -> None:
    n = bridge.node
    bridge.send(JOINT_NAMES, np.full(NUM_JOINTS, 0.1), ns_to_stamp(1))
    bridge.arrive()
    np.testing.assert_array_equal(n._setpoint, Q0 + 0.1)
    n._on_program_running(Bool(data=False))  # the operator stops the program ...
    jogged = Q0 + 0.1
    jogged[0] += 1.0  # ... jogs shoulder_pan by 1 rad with the pendant ...
    bridge.driver_joints(jogged)
    n._on_program_running(Bool(data=True))  # ... and starts External Control again
    before = bridge.snapshot()
    bridge.send(JOINT_NAMES, np.zeros(NUM_JOINTS), ns_to_stamp(2))  # "stay where you are"
    assert len(bridge.trajectories) == before[0] + 1
    sent = np.array(bridge.trajectories[-1].points[0].positions)
    # Was: the trajectory went to the old setpoint, 1 rad from where the arm is.
    assert np.max(np.abs(sent - jogged)) <= bridge.cfg.max_step + 1e-12, sent - jogged


def test_implausible_driver_positions_are_ignored(bridge: Bridge) -> None:
    """A reading far outside the UR5e's range (1000 rad) was accepted and made the next
    command's path check take ~20,000 FK calls; it is refused now and changes nothing."""
    n = bridge.node
    bridge.ready()
    old, old_time = n._measured, n._status.joint_state_time
    crazy = Q0.copy()
    crazy[0] = 1000.0
    bridge.driver_joints(crazy)
    assert n._measured is old and n._status.joint_state_time == old_time
    bridge.serve_one()
