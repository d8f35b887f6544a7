"""The safety logic of the real-arm bridge (``ur_bridge_node``), free of ROS and MuJoCo.

The node is a thin adapter; everything that decides whether and how the real UR5e moves lives
here as plain functions and small classes, unit-tested without a ROS graph:

- ``UrBridgeConfig``: one field per ROS parameter, conservative defaults, ``validate()``.
- ``SafetyEnvelope.plan_step``: increment -> target. The increment is cut to the per-step
  maximum and the target is limited to the (tighter than the robot's) joint limits, by the
  rules in ``contract_server`` that the sim node applies too; then the joint-space path from
  the measured position to the target is checked against the tool0 workspace box and the
  table (forearm, wrists and tool0 must clear it).
  A path that leaves the workspace is REFUSED, never clamped.
- ``move_duration`` / ``wall_duration``: time a move from the max joint speed and acceleration
  (a cubic with zero end velocities, the shape the trajectory controller interpolates) and
  predict how the driver's speed scaling (0-100 %) stretches it.
- ``ScaledClock``: the progress of a move in "robot time" (wall time times speed scaling), so a
  timeout means "late even allowing for the slider", not "the operator slowed the robot".
- ``command_gate``: no commands while the robot program is not running, while speed scaling is
  (near) 0, or while the driver's state is missing or stale.
- ``Watchdog``: the agent is silent when no command came for ``watchdog_timeout_s``.
- ``check_joint_names``: refuse a driver that is not a UR arm.

Why joint limits clamp but the workspace refuses (a safety decision, not a convenience):
a clamped joint target is inside the validated envelope by construction, it is the same
deterministic saturation the agent met in the sim (so the learned behaviour transfers), and it
is reported on ``pccl/arm_status`` every time (moved=true). Refusing it instead would turn every
exploratory push against a limit into a crashed run (the agent raises on a refusal), and the
usual reaction to a system that keeps stopping is to widen its limits, which is the unsafe
outcome. ``joint_limit_policy: refuse`` is there for cells that want fail-stop anyway.
A workspace violation has no such safe projection: the nearest in-box configuration is
ambiguous in joint space and any guess is a motion nobody commanded, so it is refused with the
reason (which frame, where, how far along the path) and the arm does not move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_JOINT_VELOCITY,
    MAX_STEP_RAD,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
    order_by_name,
    validate_joint_vector,
)
from pccl_sim_bridge.contract_server import cut_increment, limit_target, step_clamp_note
from pccl_sim_bridge.kinematics import HEIGHT_CHECK_FRAMES, UR5eKinematics

PI = math.pi
COMMAND_INTERFACES = ("trajectory", "forward_position")
JOINT_LIMIT_POLICIES = ("clamp", "refuse")

DEFAULT_JOINT_LOWER = (-PI, -PI, -0.9 * PI, -(2 * PI - 0.2), -PI, -PI)
DEFAULT_JOINT_UPPER = (PI, 0.0, 0.9 * PI, 2 * PI - 0.2, PI, PI)
"""Tighter joint limits (rad). shoulder_pan, wrist_2 and wrist_3: one turn (the goal sampler's
box; it also bounds the cable twist); shoulder_lift in [-pi, 0]: the upper arm stays above the
shoulder's horizontal plane; elbow: 18 degrees off its +-pi self-collision stops; wrist_1: the
robot's +-2 pi less 0.2 rad, because with the paper's wrist coupling the reachable goals need
wrist_1 anywhere in about [-2.1, 4.8] rad."""


@dataclass
class UrBridgeConfig:
    """Settings of the real-arm bridge; ``ur_bridge_node`` declares one ROS parameter per field.

    Defaults are conservative: slow moves, tighter limits than the robot's, a table check.
    """

    # --- the driver's interface -------------------------------------------------------
    driver_namespace: str = "/"
    """Namespace of the Universal_Robots_ROS2_Driver (its controllers' topics live under it)."""
    driver_joint_states_topic: str = "joint_states"
    """The driver's joint_states topic, relative to driver_namespace (absolute if it starts
    with '/'). The bridge's own contract joint_states must resolve to another name."""
    joint_prefix: str = ""
    """Prefix of the driver's joint names (the driver's tf_prefix, e.g. 'ur_'); stripped before
    the names are checked and mapped, added to every command."""
    command_interface: str = "trajectory"
    """'trajectory': one trajectory_msgs/JointTrajectory per step to
    <trajectory_controller>/joint_trajectory; 'forward_position': the bridge streams
    interpolated std_msgs/Float64MultiArray setpoints to <forward_controller>/commands."""
    trajectory_controller: str = "scaled_joint_trajectory_controller"
    """Controller that receives the trajectories (command_interface 'trajectory')."""
    controller_applies_speed_scaling: bool = True
    """True for the driver's scaled_joint_trajectory_controller (it slows its own progress with
    the speed scaling). False for a plain joint_trajectory_controller: the bridge then stretches
    each point's time by 100 / speed_scaling when it sends it."""
    forward_controller: str = "forward_position_controller"
    """Controller that receives streamed positions (command_interface 'forward_position'); its
    joints must be configured in the UR order shoulder_pan ... wrist_3."""
    status_controller: str = "io_and_status_controller"
    """Controller that publishes <status_controller>/robot_program_running (std_msgs/Bool)."""
    speed_scaling_topic: str = "speed_scaling_state_broadcaster/speed_scaling"
    """std_msgs/Float64 speed scaling in percent (0-100), relative to driver_namespace."""

    # --- safety ---------------------------------------------------------------------------
    joint_lower: tuple[float, ...] = DEFAULT_JOINT_LOWER
    """Lower joint limits (rad), JOINT_NAMES order; must lie inside the robot's limits."""
    joint_upper: tuple[float, ...] = DEFAULT_JOINT_UPPER
    """Upper joint limits (rad), JOINT_NAMES order; must lie inside the robot's limits."""
    joint_limit_policy: str = "clamp"
    """'clamp': a target beyond joint_lower/joint_upper is clamped onto them (as the sim does;
    reported on pccl/arm_status, moved=true); 'refuse': such a command is refused (moved=false)."""
    workspace_min: tuple[float, ...] = (-0.95, -0.95, 0.05)
    """Lower corner (m) of the box tool0 must stay in, in base_link (x, y, z). Set the box to
    the cell; the defaults keep tool0 within 0.95 m of the base axis and 5 cm above the table."""
    workspace_max: tuple[float, ...] = (0.95, 0.95, 1.2)
    """Upper corner (m) of the box tool0 must stay in, in base_link (x, y, z). The default z
    is above the arm's reach (upright, tool0 is at 1.08 m): lower it under a cell ceiling."""
    table_height: float = 0.0
    """Height of the table plane in base_link (m); the robot stands on it."""
    min_clearance: float = 0.05
    """Forearm, wrists and tool0 must stay this far above the table (m) along the whole move."""
    path_check_step: float = 0.05
    """Largest joint change (rad) between two checked poses along a move's joint-space path."""
    max_step: float = MAX_STEP_RAD
    """Largest joint change per step (rad); bigger increments are cut to it (as in the sim)."""
    max_joint_speed: float = 0.5
    """Peak joint speed (rad/s) a move is timed for, at 100 % speed scaling (UR5e: pi)."""
    max_joint_acceleration: float = 2.0
    """Peak joint acceleration (rad/s^2) a move is timed for, at 100 % speed scaling."""
    min_move_duration: float = 0.1
    """Shortest time (s) given to any move, even a tiny one."""
    watchdog_timeout_s: float = 5.0
    """Agent silent: if no command came for this long while a step's move is still executing,
    the bridge sends a stop (hold the current position) and answers with the measured state.
    Must exceed a full max_step move at 100 % speed scaling."""
    stop_duration_s: float = 0.2
    """time_from_start of the single hold point a stop sends (s)."""
    dry_run: bool = False
    """Log the trajectory each command would send, publish nothing to the driver, and answer at
    once with the current measured joint state (the program-running and speed-scaling gates do
    not apply: nothing moves)."""

    # --- lockstep ---------------------------------------------------------------------------
    initial_pose: tuple[float, ...] = tuple(PAPER_INITIAL_POSE.tolist())
    """Joint angles (rad) that pccl/reset moves to: the paper's start pose by default."""
    goal_tolerance: float = 0.002
    """A move has arrived when every joint is this close to its target (rad) ..."""
    settle_velocity_tol: float = 0.02
    """... and, if the driver reports velocities, moves slower than this (rad/s)."""
    settle_timeout_s: float = 1.0
    """How long past a move's (speed-scaled) duration to wait for arrival before stopping and
    answering with the measured state and a warning (s of robot time)."""
    reset_timeout_s: float = 60.0
    """Wall-clock bound on a reset move (s); on expiry the arm is stopped and reset fails."""
    state_timeout_s: float = 0.5
    """Commands are refused while the driver's newest joint_states is older than this (s)."""
    speed_scaling_timeout_s: float = 1.0
    """Commands are refused while the newest speed scaling is older than this (s); 0 = use the
    last value however old (for driver versions that publish it only on change)."""
    min_speed_scaling: float = 1.0
    """Commands are refused while speed scaling (percent) is below this (and always at 0)."""
    startup_timeout_s: float = 10.0
    """At startup the driver's joint_states (and, unless dry_run, a subscriber of the command
    topic) must appear within this time (s), or the node exits with code 2."""
    control_rate_hz: float = 100.0
    """Rate of the bridge's control tick: timeouts, watchdog, forward_position streaming."""
    idle_publish_hz: float = 10.0
    """Rate of contract joint_states + ee_pose while no command arrives (0 = off), as sim_node."""

    def validate(self, kinematics: UR5eKinematics | None = None) -> None:
        """Raise ValueError naming the first field that is out of range."""
        for name in ("driver_namespace", "driver_joint_states_topic", "trajectory_controller",
                     "forward_controller", "status_controller", "speed_scaling_topic"):
            value = getattr(self, name)
            if not value or any(c.isspace() for c in value):
                raise ValueError(f"{name} must be a non-empty ROS name, got {value!r}")
        if any(c.isspace() or c == "/" for c in self.joint_prefix):
            raise ValueError(f"joint_prefix must not contain '/' or spaces: {self.joint_prefix!r}")
        if self.command_interface not in COMMAND_INTERFACES:
            raise ValueError(f"command_interface must be one of {COMMAND_INTERFACES}, "
                             f"got '{self.command_interface}'")
        if self.joint_limit_policy not in JOINT_LIMIT_POLICIES:
            raise ValueError(f"joint_limit_policy must be one of {JOINT_LIMIT_POLICIES}, "
                             f"got '{self.joint_limit_policy}'")
        lower = _finite_vector("joint_lower", self.joint_lower, NUM_JOINTS)
        upper = _finite_vector("joint_upper", self.joint_upper, NUM_JOINTS)
        if np.any(lower >= upper):
            raise ValueError("joint_lower must be < joint_upper on every joint")
        if np.any(lower < POSITION_LIMITS[:, 0]):
            raise ValueError(f"joint_lower {lower.tolist()} must lie inside the robot's limits "
                             f"{POSITION_LIMITS[:, 0].tolist()}")
        if np.any(upper > POSITION_LIMITS[:, 1]):
            raise ValueError(f"joint_upper {upper.tolist()} must lie inside the robot's limits "
                             f"{POSITION_LIMITS[:, 1].tolist()}")
        wmin = _finite_vector("workspace_min", self.workspace_min, 3)
        wmax = _finite_vector("workspace_max", self.workspace_max, 3)
        if np.any(wmin >= wmax):
            raise ValueError("workspace_min must be < workspace_max on x, y and z")
        if not math.isfinite(self.table_height):
            raise ValueError(f"table_height must be finite, got {self.table_height}")
        _positive("min_clearance", self.min_clearance, allow_zero=True)
        _positive("path_check_step", self.path_check_step)
        if not (0 < self.max_step <= MAX_STEP_RAD + 1e-12):
            raise ValueError(f"max_step must be in (0, pi/6], got {self.max_step}")
        _positive("max_joint_speed", self.max_joint_speed)
        ur_speed = float(np.min(MAX_JOINT_VELOCITY))
        if self.max_joint_speed > ur_speed:
            raise ValueError(f"max_joint_speed must be <= the UR5e's {ur_speed:.4f} rad/s, "
                             f"got {self.max_joint_speed}")
        _positive("max_joint_acceleration", self.max_joint_acceleration)
        _positive("min_move_duration", self.min_move_duration)
        _positive("stop_duration_s", self.stop_duration_s)
        _positive("goal_tolerance", self.goal_tolerance)
        _positive("settle_velocity_tol", self.settle_velocity_tol)
        _positive("settle_timeout_s", self.settle_timeout_s)
        _positive("reset_timeout_s", self.reset_timeout_s)
        _positive("state_timeout_s", self.state_timeout_s)
        _positive("speed_scaling_timeout_s", self.speed_scaling_timeout_s, allow_zero=True)
        if not (0.0 <= self.min_speed_scaling < 100.0):
            raise ValueError(f"min_speed_scaling must be in [0, 100) percent, "
                             f"got {self.min_speed_scaling}")
        _positive("startup_timeout_s", self.startup_timeout_s)
        _positive("control_rate_hz", self.control_rate_hz)
        _positive("idle_publish_hz", self.idle_publish_hz, allow_zero=True)
        _positive("watchdog_timeout_s", self.watchdog_timeout_s)
        full_step = self.full_step_duration()
        if self.watchdog_timeout_s <= full_step:
            raise ValueError(
                f"watchdog_timeout_s ({self.watchdog_timeout_s} s) must exceed a full max_step "
                f"move at 100 % speed scaling ({full_step:.3f} s), or it stops normal steps")
        q0 = _finite_vector("initial_pose", self.initial_pose, NUM_JOINTS)
        if np.any(q0 < lower) or np.any(q0 > upper):
            raise ValueError(f"initial_pose {q0.tolist()} is outside joint_lower/joint_upper")
        envelope = SafetyEnvelope(self, kinematics or _default_kinematics(), validate=False)
        reason = envelope.pose_violation(q0)
        if reason is not None:
            raise ValueError(f"initial_pose {q0.tolist()} is unsafe: {reason}")

    # -- derived ---------------------------------------------------------------------------
    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.joint_lower, dtype=np.float64)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.joint_upper, dtype=np.float64)

    def full_step_duration(self) -> float:
        """Duration (s, at 100 %) of a move of max_step on every joint."""
        return move_duration(np.full(NUM_JOINTS, self.max_step), self.max_joint_speed,
                             self.max_joint_acceleration, self.min_move_duration)


def _finite_vector(name: str, values: tuple[float, ...], size: int) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {size} finite numbers, got {list(values)}")
    return arr


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value}")


_KINEMATICS: UR5eKinematics | None = None


def _default_kinematics() -> UR5eKinematics:
    global _KINEMATICS
    if _KINEMATICS is None:
        _KINEMATICS = UR5eKinematics()
    return _KINEMATICS


# --- timing ---------------------------------------------------------------------------------
def move_duration(delta: np.ndarray, max_speed: float, max_acceleration: float,
                  min_duration: float = 0.0) -> float:
    """Shortest time (s) for a cubic move of ``delta`` (6,) rad (zero velocity at both ends)
    within ``max_speed`` and ``max_acceleration``: a cubic over T peaks at 1.5 |delta| / T in
    velocity and 6 |delta| / T^2 in acceleration. At least ``min_duration``."""
    span = float(np.max(np.abs(delta)))
    return max(1.5 * span / max_speed, math.sqrt(6.0 * span / max_acceleration), min_duration)


def speed_fraction(speed_scaling_percent: float | None) -> float:
    """The driver's speed scaling (0-100 %, None = unknown) as a fraction in [0, 1]."""
    if speed_scaling_percent is None or not math.isfinite(speed_scaling_percent):
        return 0.0
    return min(1.0, max(0.0, speed_scaling_percent / 100.0))


def wall_duration(duration: float, speed_scaling_percent: float | None) -> float:
    """Wall-clock time (s) a move of ``duration`` (at 100 %) takes at the given speed scaling
    (inf at 0: a scaled controller makes no progress)."""
    fraction = speed_fraction(speed_scaling_percent)
    return math.inf if fraction <= 0.0 else duration / fraction


def cubic_setpoint(start: np.ndarray, target: np.ndarray, fraction: float) -> np.ndarray:
    """Position at ``fraction`` in [0, 1] of the time along the cubic from start to target."""
    s = min(1.0, max(0.0, fraction))
    return start + (target - start) * (3.0 * s * s - 2.0 * s * s * s)


class ScaledClock:
    """Progress of one move in robot time: wall time advanced at the speed-scaling rate, as the
    scaled trajectory controller advances its own trajectory."""

    def __init__(self, duration: float) -> None:
        if not (duration >= 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be finite and >= 0, got {duration}")
        self.duration = duration
        self.elapsed = 0.0

    def advance(self, dt: float, fraction: float) -> None:
        """Add ``dt`` wall seconds at speed fraction ``fraction`` (clipped to [0, 1])."""
        if dt > 0:
            self.elapsed += dt * min(1.0, max(0.0, fraction))

    @property
    def fraction(self) -> float:
        """How much of the move's time has passed, in [0, 1]."""
        return 1.0 if self.duration <= 0 else min(1.0, self.elapsed / self.duration)

    def overdue(self, margin: float) -> bool:
        """True once the move is ``margin`` robot-seconds past its duration."""
        return self.elapsed > self.duration + margin


# --- safety envelope ------------------------------------------------------------------------
@dataclass(frozen=True)
class StepPlan:
    """What a command becomes: a target, or a refusal with its reason."""

    target: np.ndarray | None  # (6,) rad, None when refused
    refused: str | None = None
    step_clamped: bool = False  # some |increment| exceeded max_step and was cut to it
    limit_clamped: bool = False  # the target was clamped onto joint_lower/joint_upper
    notes: tuple[str, ...] = field(default_factory=tuple)  # what was clamped, for the status


class SafetyEnvelope:
    """Joint limits, per-step maximum, tool0 workspace box and table clearance."""

    def __init__(self, config: UrBridgeConfig, kinematics: UR5eKinematics | None = None,
                 validate: bool = True) -> None:
        if validate:
            config.validate(kinematics)
        self.config = config
        self.kinematics = kinematics or _default_kinematics()
        self.lower = config.lower
        self.upper = config.upper
        self.box_min = np.asarray(config.workspace_min, dtype=np.float64)
        self.box_max = np.asarray(config.workspace_max, dtype=np.float64)
        self.floor = config.table_height + config.min_clearance

    # -- checks ---------------------------------------------------------------------------
    def limit_violation(self, q: np.ndarray) -> str | None:
        """Why ``q`` (6,) breaks joint_lower/joint_upper, or None."""
        bad = [f"{JOINT_NAMES[i]}={q[i]:.4f} outside [{self.lower[i]:.4f}, {self.upper[i]:.4f}]"
               for i in range(NUM_JOINTS) if not (self.lower[i] <= q[i] <= self.upper[i])]
        return None if not bad else "joint limits: " + ", ".join(bad)

    def pose_violation(self, q: np.ndarray) -> str | None:
        """Why the pose at ``q`` leaves the workspace box or nears the table, or None."""
        position = self.kinematics.fk(q).position
        outside = [f"{axis}={position[i]:.3f} m not in [{self.box_min[i]:.3f}, "
                   f"{self.box_max[i]:.3f}]" for i, axis in enumerate("xyz")
                   if not (self.box_min[i] <= position[i] <= self.box_max[i])]
        if outside:
            return "tool0 leaves the workspace box: " + ", ".join(outside)
        heights = self.kinematics.frame_heights(q)
        low = [f"{frame} at z={h:.3f} m" for frame, h in zip(HEIGHT_CHECK_FRAMES, heights,
                                                              strict=True) if h < self.floor]
        if low:
            return (f"below the table clearance (z >= {self.floor:.3f} m in base_link): "
                    + ", ".join(low))
        return None

    def path_violation(self, start: np.ndarray, target: np.ndarray) -> str | None:
        """Why the joint-space straight line start -> target is unsafe, or None.

        The trajectory controller interpolates every joint with the same time scaling from a
        rest start, so the path is that straight line. Poses are checked every
        ``path_check_step`` rad, the target included; the start itself is not (the arm is
        already there: refusing it would only trap an arm that starts outside).
        """
        start = np.asarray(start, dtype=np.float64)
        target = np.asarray(target, dtype=np.float64)
        span = float(np.max(np.abs(target - start)))
        n = max(1, math.ceil(span / self.config.path_check_step - 1e-12))
        for k in range(1, n + 1):
            s = k / n
            reason = self.pose_violation(start + (target - start) * s)
            if reason is not None:
                where = "the target" if k == n else f"{100 * s:.0f} % of the way to the target"
                return f"{reason} (at {where})"
        return None

    # -- a step ---------------------------------------------------------------------------
    def plan_step(self, base: np.ndarray, measured: np.ndarray, increment: np.ndarray
                  ) -> StepPlan:
        """Target for ``increment`` (6,) applied to ``base`` (the last target), checked on the
        path from ``measured`` (where the arm is). Raises ContractError on NaN/inf/size."""
        increment = validate_joint_vector(increment, "joint increment")
        cut, step_clamped = cut_increment(increment, self.config.max_step)
        notes: list[str] = []
        if step_clamped:
            notes.append(step_clamp_note(increment, self.config.max_step))
        # A joint already outside the bridge's limits (the arm may start there) may move
        # back towards them, at most one step, but never further out (``limit_target``).
        target, limit_clamped = limit_target(base, cut, self.lower, self.upper)
        if limit_clamped:
            limit_reason = self.limit_violation(base + cut)
            if self.config.joint_limit_policy == "refuse":
                return StepPlan(None, f"target outside the bridge's {limit_reason}",
                                step_clamped, True, tuple(notes))
            notes.append(f"target clamped onto the bridge's {limit_reason}")
        reason = self.path_violation(measured, target)
        if reason is not None:
            return StepPlan(None, reason, step_clamped, limit_clamped, tuple(notes))
        return StepPlan(target, None, step_clamped, limit_clamped, tuple(notes))

    def plan_reset(self, measured: np.ndarray) -> str | None:
        """Why moving from ``measured`` to the initial pose is unsafe, or None."""
        return self.path_violation(measured, np.asarray(self.config.initial_pose))

    def duration(self, start: np.ndarray, target: np.ndarray) -> float:
        """Time (s at 100 % speed scaling) of the move start -> target."""
        cfg = self.config
        return move_duration(np.asarray(target) - np.asarray(start), cfg.max_joint_speed,
                             cfg.max_joint_acceleration, cfg.min_move_duration)


# --- the driver's state ---------------------------------------------------------------------
@dataclass
class DriverStatus:
    """What the bridge last heard from the driver (times from a monotonic clock, s)."""

    program_running: bool | None = None  # None: nothing received yet
    speed_scaling: float | None = None  # percent, None: nothing received yet
    speed_scaling_time: float = -math.inf
    joint_state_time: float = -math.inf


def command_gate(status: DriverStatus, now: float, config: UrBridgeConfig,
                 need_motion: bool = True) -> str | None:
    """Why a command must be refused right now, or None.

    With ``need_motion`` False (dry run) only a fresh joint state is required.
    """
    if status.joint_state_time == -math.inf:
        return "no joint_states received from the driver yet"
    age = now - status.joint_state_time
    if age > config.state_timeout_s:
        return (f"the driver's joint_states is stale ({age:.2f} s old, limit "
                f"{config.state_timeout_s} s)")
    if not need_motion:
        return None
    if status.program_running is None:
        return (f"no {config.status_controller}/robot_program_running received yet: is the "
                "External Control program running on the robot?")
    if not status.program_running:
        return (f"{config.status_controller}/robot_program_running is false: start the External "
                "Control program on the teach pendant")
    if status.speed_scaling is None:
        return "no speed scaling received from the driver yet"
    scaling_age = now - status.speed_scaling_time
    if config.speed_scaling_timeout_s > 0 and scaling_age > config.speed_scaling_timeout_s:
        return (f"the driver's speed scaling is stale ({scaling_age:.2f} s old, limit "
                f"{config.speed_scaling_timeout_s} s)")
    if status.speed_scaling <= 0.0 or status.speed_scaling < config.min_speed_scaling:
        return (f"speed scaling is {status.speed_scaling:.1f} % (minimum "
                f"{config.min_speed_scaling:.1f} %): the robot would not move (slider at 0, "
                "paused, or a safeguard stop)")
    return None


def arrived(position: np.ndarray, target: np.ndarray, velocity: np.ndarray | None,
            config: UrBridgeConfig) -> bool:
    """Within goal_tolerance of ``target`` and, when velocities are known, settled."""
    if float(np.max(np.abs(position - target))) > config.goal_tolerance:
        return False
    return velocity is None or float(np.max(np.abs(velocity))) <= config.settle_velocity_tol


class Watchdog:
    """The agent is silent once nothing was ``feed``-ed for ``timeout_s`` (monotonic s)."""

    def __init__(self, timeout_s: float, now: float) -> None:
        self.timeout_s = timeout_s
        self.last_feed = now

    def feed(self, now: float) -> None:
        self.last_feed = now

    def silent_for(self, now: float) -> float:
        return now - self.last_feed

    def expired(self, now: float) -> bool:
        return self.silent_for(now) > self.timeout_s


# --- joint names ----------------------------------------------------------------------------
def strip_prefix(names: list[str] | tuple[str, ...], prefix: str) -> list[str]:
    """``names`` without ``prefix`` (a name without it is kept whole, and then unknown)."""
    return [n[len(prefix):] if prefix and n.startswith(prefix) else n for n in names]


def check_joint_names(names: list[str] | tuple[str, ...], prefix: str = "") -> str | None:
    """Why ``names`` are not exactly the six UR joints (any order, after ``prefix``), or None."""
    stripped = strip_prefix(names, prefix)
    if len(stripped) == NUM_JOINTS and sorted(stripped) == sorted(JOINT_NAMES):
        return None
    with_prefix = f" with joint_prefix '{prefix}'" if prefix else ""
    return (f"the driver's joint names {list(names)} are not a UR arm's six joints "
            f"{list(JOINT_NAMES)}{with_prefix}")


def map_driver_vector(names: list[str], values: list[float] | np.ndarray, prefix: str,
                      what: str) -> np.ndarray | None:
    """``values`` of a driver message in JOINT_NAMES order; None if the field is empty.

    Raises ContractError on wrong names, a length mismatch or non-finite values."""
    if len(values) == 0:
        return None
    return order_by_name(strip_prefix(names, prefix), values, what)


def driver_topic(namespace: str, name: str) -> str:
    """Absolute name of a driver topic: ``name`` under ``namespace`` unless it is absolute."""
    if name.startswith("/"):
        return name
    parts = [p for p in namespace.split("/") if p] + [p for p in name.split("/") if p]
    return "/" + "/".join(parts)
