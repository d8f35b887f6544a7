"""Names and facts every PCCL node and external client agrees on.

Pure Python on purpose: the simulator, the task and the learner import these constants
without pulling in rclpy. Topic and service names are relative so a namespace can host
several arms (``/arm_left/joint_states``, ...).
"""

from __future__ import annotations

import math

import numpy as np

# --- topics and services (fixed: external clients rely on them) -------------------------
JOINT_STATES_TOPIC = "joint_states"
"""sensor_msgs/JointState, arm -> all; UR driver joint names, map by name."""
EE_POSE_TOPIC = "pccl/ee_pose"
"""geometry_msgs/PoseStamped, arm -> agent; tool0 in ``base_link`` from Pinocchio FK."""
JOINT_INCREMENT_TOPIC = "pccl/joint_increment"
"""sensor_msgs/JointState used as a command; ``position`` = increments in rad."""
RESET_SERVICE = "pccl/reset"
"""std_srvs/Trigger: back to the initial pose, answered once the arm is there."""
EPOCH_TOPIC = "pccl/epoch"
"""std_msgs/Int64, agent -> curriculum: the epoch the agent is starting."""
EPSILON_TOPIC = "pccl/epsilon"
"""std_msgs/Float64, curriculum -> agent, latched (RELIABLE + TRANSIENT_LOCAL, depth 1)."""
CURRICULUM_TOPIC = "pccl/curriculum"
"""std_msgs/Float64MultiArray, curriculum -> agent, latched: ``data = [epoch, epsilon]``.

Float64 on ``pccl/epsilon`` carries no epoch; this pair lets the agent check that the epsilon
it holds is the one for the epoch it announced. Published just before ``pccl/epsilon``.
"""
TRAIN_SUCCESS_TOPIC = "pccl/train_success"
"""std_msgs/Float64MultiArray, agent -> curriculum, latched: the training success rate of
every epoch so far (``data[j]`` = epoch j), published before each epoch is announced. The
adaptive schedule is a function of it, so a restarted curriculum node needs no state."""
CURRICULUM_LAYOUT_LABEL = "epoch,epsilon"
"""``layout.dim[0].label`` of the ``pccl/curriculum`` array (size 2, stride 2)."""
GOAL_TOPIC = "pccl/goal"
"""geometry_msgs/PoseStamped, external -> agent: a pose to reach in serve mode."""
REACH_RESULT_TOPIC = "pccl/reach_result"
"""diagnostic_msgs/DiagnosticStatus, agent -> external: success, steps, final errors."""
ARM_STATUS_TOPIC = "pccl/arm_status"
"""diagnostic_msgs/DiagnosticStatus, arm -> all: why a command was refused or clamped."""

# --- frames ----------------------------------------------------------------------------
BASE_FRAME = "base_link"
"""REP-103 frame of every pose on the contract (x forward, y left, z up)."""
TOOL_FRAME = "tool0"
"""The flange frame whose pose is reached (z out of the flange)."""

# --- the UR5e joints (UR driver names and ur_description joint_limits.yaml) -------------
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
NUM_JOINTS = len(JOINT_NAMES)

POSITION_LIMITS = np.array(
    [
        [-2 * math.pi, 2 * math.pi],
        [-2 * math.pi, 2 * math.pi],
        [-math.pi, math.pi],  # ROS halves the elbow's range: beyond +-pi it self-collides
        [-2 * math.pi, 2 * math.pi],
        [-2 * math.pi, 2 * math.pi],
        [-2 * math.pi, 2 * math.pi],
    ]
)  # (6, 2) rad
POSITION_LIMITS.setflags(write=False)
MAX_JOINT_VELOCITY = np.full(NUM_JOINTS, math.pi)  # (6,) rad/s
MAX_JOINT_VELOCITY.setflags(write=False)
MAX_EFFORT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])  # (6,) Nm
MAX_EFFORT.setflags(write=False)

MAX_STEP_RAD = math.pi / 6
"""Largest joint change one step may command (the paper's action scale)."""

PAPER_INITIAL_POSE = np.array(
    [-math.pi / 2, -math.pi / 2, 0.0, math.pi / 2, math.pi / 2, -math.pi / 2]
)  # (6,) rad, the paper's start of every episode
PAPER_INITIAL_POSE.setflags(write=False)


class ContractError(ValueError):
    """A message or value that breaks the contract; the text says what and why."""


def validate_joint_vector(values: object, what: str = "joint vector") -> np.ndarray:
    """Return ``values`` as a finite float64 (6,) array or raise ContractError."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (NUM_JOINTS,):
        raise ContractError(f"{what} must have {NUM_JOINTS} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContractError(f"{what} has non-finite values: {arr.tolist()}")
    return arr


def order_by_name(names: list[str] | tuple[str, ...], values: list[float] | np.ndarray,
                  what: str = "joint vector") -> np.ndarray:
    """Map ``values`` given for ``names`` onto JOINT_NAMES order; never trust the index.

    Raises ContractError on a length mismatch, an unknown, missing or duplicate name, or a
    non-finite value. Extra joints are refused too: a command must name exactly six.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if tuple(names) == JOINT_NAMES and len(values) == NUM_JOINTS:  # every answer of our nodes
        return validate_joint_vector(values.copy(), what)
    names = list(names)
    if len(names) != len(values):
        raise ContractError(f"{what}: {len(names)} names but {len(values)} values")
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise ContractError(f"{what}: duplicate joint names {dupes}")
    unknown = sorted(set(names) - set(JOINT_NAMES))
    if unknown:
        raise ContractError(f"{what}: unknown joint names {unknown}; expected {list(JOINT_NAMES)}")
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing:
        raise ContractError(f"{what}: missing joints {missing}")
    index = {n: i for i, n in enumerate(names)}
    ordered = np.array([values[index[n]] for n in JOINT_NAMES])
    return validate_joint_vector(ordered, what)


def within_limits(q: np.ndarray, limits: np.ndarray = POSITION_LIMITS) -> bool:
    """True when every joint of ``q`` (6,) lies inside ``limits`` (6, 2), inclusive."""
    return bool(np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1]))
