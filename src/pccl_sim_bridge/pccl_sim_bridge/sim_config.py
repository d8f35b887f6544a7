"""The simulator's settings, importable without MuJoCo (the agent and the nodes build them).

One dataclass, one ROS parameter per field in ``sim_node``; ``validate`` says which field is
out of range before any model is compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pccl_msgs_py.contract import (
    MAX_JOINT_VELOCITY,
    MAX_STEP_RAD,
    NUM_JOINTS,
    PAPER_INITIAL_POSE,
    POSITION_LIMITS,
)

MODES = ("dynamic", "kinematic")


@dataclass
class SimConfig:
    """Simulator settings; the sim node declares one ROS parameter per field."""

    mode: str = "kinematic"
    """'kinematic' (ideal tracking; what train and serve start by default, so a standalone
    sim_node is the same arm) or 'dynamic' (servos, gravity, settling)."""
    control_period: float = 0.6
    """Most simulated seconds one step may take (s). Must cover a full pi/6 move within the
    velocity and acceleration limits (0.35 s at the defaults) plus settling."""
    timestep: float = 0.004
    """Physics substep (s). Against a 0.5 ms reference (implicitfast integrator, 300 random
    pi/6 steps, benchmarks/bench_timestep.py): up to 8 ms every step settles within ~1 mm
    of the reference's end pose (the settle tolerance's own size), at 10 ms 4 % of steps no
    longer settle and end 2 cm off. 4 ms keeps a factor of two from that edge, at half the
    substeps of 2 ms (docs/benchmarks.md)."""
    substeps_per_check: int = 5
    """Substeps run in C between two settle checks; one setpoint update per check."""
    settle_position_tol: float = 1e-3
    """A step is settled when every joint is this close to its setpoint (rad) ..."""
    settle_velocity_tol: float = 0.02
    """... and moves slower than this (rad/s)."""
    servo_kp: tuple[float, ...] = (8000.0, 8000.0, 8000.0, 2000.0, 2000.0, 2000.0)
    """Position servo stiffness per joint (Nm/rad)."""
    servo_damping_ratio: float = 1.0
    """Servo damping as a ratio of critical, at the initial pose's joint inertia."""
    armature: float = 0.1
    """Rotor inertia reflected at each joint (kg m^2), as in common UR5e models."""
    initial_pose: tuple[float, ...] = tuple(PAPER_INITIAL_POSE.tolist())
    """Joint angles (rad) that reset() returns to: the paper's start pose by default."""
    max_acceleration: float = 25.0
    """Joint acceleration bound (rad/s^2) used to time each move. Measured: at 40 the
    shoulder torque saturates (150 Nm) on full pi/6 steps and the arm then catches up at
    up to 1.08x the velocity limit; at 25 the peak stays at 0.73x (2.3 rad/s)."""
    max_step: float = MAX_STEP_RAD
    """Largest joint change per step (rad); bigger increments are clamped to it."""
    position_noise_std: float = 0.0
    """Std of Gaussian noise added to reported joint positions (rad); 0 = exact."""
    actuation_delay_s: float = 0.0
    """Dynamic mode: dead time (s) between a command and the start of its motion, during
    which the servos keep the previous command, as a real controller's latency. It counts
    against control_period."""
    seed: int = 0
    """Seed of the simulator's own randomness (sensor noise)."""
    urdf_path: str = ""
    """Robot description to load; empty = the shipped UR5e."""
    limits: np.ndarray = field(default_factory=lambda: POSITION_LIMITS.copy())

    def validate(self) -> None:
        """Raise ValueError naming the first field that is out of range."""
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got '{self.mode}'")
        if not (self.timestep > 0 and math.isfinite(self.timestep)):
            raise ValueError(f"timestep must be > 0, got {self.timestep}")
        if not (0 < self.max_step <= MAX_STEP_RAD + 1e-12):
            raise ValueError(f"max_step must be in (0, pi/6], got {self.max_step}")
        if not (math.isfinite(self.max_acceleration) and self.max_acceleration > 0):
            raise ValueError(f"max_acceleration must be > 0, got {self.max_acceleration}")
        min_period = move_duration(np.full(NUM_JOINTS, self.max_step), self.max_acceleration)
        if not (math.isfinite(self.actuation_delay_s) and 0 <= self.actuation_delay_s <= 1.0):
            raise ValueError(f"actuation_delay_s must be in [0, 1], got {self.actuation_delay_s}")
        min_period += self.actuation_delay_s
        if not (math.isfinite(self.control_period) and self.control_period >= min_period):
            raise ValueError(
                f"control_period must be >= {min_period:.4f} s (actuation delay plus a full "
                f"max_step move within the velocity and acceleration limits), got "
                f"{self.control_period}")
        if self.substeps_per_check < 1:
            raise ValueError(f"substeps_per_check must be >= 1, got {self.substeps_per_check}")
        if not (self.settle_position_tol > 0 and self.settle_velocity_tol > 0):
            raise ValueError("settle_position_tol and settle_velocity_tol must be > 0")
        if len(self.servo_kp) != NUM_JOINTS or min(self.servo_kp) <= 0:
            raise ValueError(f"servo_kp must be {NUM_JOINTS} positive gains, got {self.servo_kp}")
        if self.servo_damping_ratio <= 0 or self.armature < 0:
            raise ValueError("servo_damping_ratio must be > 0 and armature >= 0")
        if not (self.position_noise_std >= 0 and math.isfinite(self.position_noise_std)):
            raise ValueError(f"position_noise_std must be >= 0, got {self.position_noise_std}")
        q0 = np.asarray(self.initial_pose, dtype=np.float64)
        if q0.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"initial_pose must be {NUM_JOINTS} finite angles, got {q0.tolist()}")
        if np.any(q0 < self.limits[:, 0]) or np.any(q0 > self.limits[:, 1]):
            raise ValueError(f"initial_pose {q0.tolist()} is outside the joint limits")


def move_duration(delta: np.ndarray, max_acceleration: float) -> float:
    """Shortest time (s) for a cubic move of ``delta`` (6,) rad within the velocity and
    acceleration limits: a cubic peaks at 1.5 delta / T in velocity and 6 delta / T^2 in
    acceleration."""
    span = np.abs(delta)
    by_velocity = float(np.max(1.5 * span / MAX_JOINT_VELOCITY))
    by_acceleration = float(np.sqrt(np.max(6.0 * span / max_acceleration)))
    return max(by_velocity, by_acceleration)


def move_durations(deltas: np.ndarray, max_acceleration: float) -> np.ndarray:
    """``move_duration`` of each row of ``deltas`` (k, 6): (k,) s, the same figures bit for
    bit (the same elementwise arithmetic, exact maxima), for arms stepped together."""
    span = np.abs(deltas)
    by_velocity = np.max(1.5 * span / MAX_JOINT_VELOCITY, axis=-1)
    by_acceleration = np.sqrt(np.max(6.0 * span / max_acceleration, axis=-1))
    return np.maximum(by_velocity, by_acceleration)


def cubic_servo_command(start: np.ndarray, delta: np.ndarray, duration: float | list[float],
                        t: float, velocity_gain: np.ndarray) -> np.ndarray:
    """Servo setpoints at ``t`` s into cubic moves (zero velocity at both ends) from
    ``start`` by ``delta`` taking ``duration`` (> t): one move, (6,) arrays and a float, or
    k moves, (k, 6) arrays and a list of k floats.

    The velocity feed-forward is folded into the position setpoint, as
    kp (q_ref + kv/kp v_ref - q) - kv qd == kp (q_ref - q) + kv (v_ref - qd); ``velocity_gain``
    is kv / kp per joint. The cubic's coefficients are Python floats per move, so one arm
    (``UR5eSim``, on its hot path) and a batch of arms compute the same bits.
    """
    if isinstance(duration, float):
        position_coef, velocity_coef = _cubic_coefficients(t / duration)
        position = start + delta * position_coef
        velocity = delta * velocity_coef / duration
        return position + velocity_gain * velocity
    coefs = np.array([_cubic_coefficients(t / d) for d in duration])  # (k, 2)
    position = start + delta * coefs[:, :1]
    velocity = delta * coefs[:, 1:] / np.asarray(duration)[:, None]
    return position + velocity_gain * velocity


def _cubic_coefficients(s: float) -> tuple[float, float]:
    """The cubic's position and (times its duration) velocity at phase s in [0, 1]."""
    return 3.0 * s**2 - 2.0 * s**3, 6.0 * s - 6.0 * s**2
