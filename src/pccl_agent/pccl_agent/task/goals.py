"""Reachable goal poses: uniform joint angles within sampling limits -> FK.

Sampling in joint space (the paper's recipe) guarantees every goal is reachable. With the
wrist coupling on, wrist_1 follows shoulder_lift and elbow as in the paper's action
equation, so goals have the same fixed tool roll that the coupled policy can reach.
Poses whose forearm, wrist or tool would be below the table plane are rejected.
Pinocchio FK, no MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pccl_agent.task.wrist import WRIST_COUPLING_RULES, couple_wrist
from pccl_msgs_py.contract import NUM_JOINTS, POSITION_LIMITS
from pccl_sim_bridge.kinematics import UR5eKinematics

PI = math.pi

DEFAULT_SAMPLING_LOWER = (-PI, -PI, -0.9 * PI, -PI, -PI, -PI)
DEFAULT_SAMPLING_UPPER = (PI, 0.0, 0.9 * PI, PI, PI, PI)
"""Default sampling box (rad). shoulder_pan and the wrists: one full turn; shoulder_lift
in [-pi, 0] keeps the upper arm above the shoulder's horizontal plane; the elbow stays 18
degrees off its +-pi self-collision stops. wrist_1 is ignored while the coupling is on."""


@dataclass
class GoalSamplerConfig:
    """How goals are drawn; one field per ROS parameter / CLI flag."""

    sampling_lower: tuple[float, ...] = DEFAULT_SAMPLING_LOWER
    """Lower bound of the uniform joint-angle box (rad), JOINT_NAMES order."""
    sampling_upper: tuple[float, ...] = DEFAULT_SAMPLING_UPPER
    """Upper bound of the uniform joint-angle box (rad), JOINT_NAMES order."""
    wrist_coupling: bool = True
    """Set wrist_1 from shoulder_lift and elbow as the paper's action equation does."""
    wrist_coupling_rule: str = "paper"
    """Which coupling sets wrist_1 (WRIST_COUPLING_RULES): 'paper' or 'planar'. The
    agent's task.wrist_coupling_rule must match it."""
    table_height: float = 0.0
    """Height of the table plane in base_link (m); the robot stands on it."""
    min_clearance: float = 0.05
    """Forearm, wrists and tool0 must stay this far above the table (m)."""
    max_tries: int = 10_000
    """Rejection-sampling attempts before giving up with an error."""

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        lower = np.asarray(self.sampling_lower, dtype=np.float64)
        upper = np.asarray(self.sampling_upper, dtype=np.float64)
        for name, arr in (("sampling_lower", lower), ("sampling_upper", upper)):
            if arr.shape != (NUM_JOINTS,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be {NUM_JOINTS} finite angles, got {arr.tolist()}")
        if np.any(lower > upper):
            raise ValueError("sampling_lower must be <= sampling_upper on every joint")
        if np.any(lower < POSITION_LIMITS[:, 0]) or np.any(upper > POSITION_LIMITS[:, 1]):
            raise ValueError("sampling_lower/sampling_upper must lie inside the joint limits")
        if not math.isfinite(self.table_height) or not math.isfinite(self.min_clearance):
            raise ValueError("table_height and min_clearance must be finite")
        if self.max_tries < 1:
            raise ValueError(f"max_tries must be >= 1, got {self.max_tries}")
        if self.wrist_coupling_rule not in WRIST_COUPLING_RULES:
            raise ValueError(f"wrist_coupling_rule must be one of {WRIST_COUPLING_RULES}, "
                             f"got '{self.wrist_coupling_rule}'")


@dataclass(frozen=True)
class Goal:
    """A reachable goal: the joint angles it came from and the tool pose they give."""

    joint_positions: np.ndarray  # (6,) rad
    position: np.ndarray  # (3,) m in base_link
    quat_xyzw: np.ndarray  # (4,)


class GoalSampler:
    """Draws goals from its own seeded generator; same seed, same goals."""

    def __init__(self, config: GoalSamplerConfig | None = None,
                 kinematics: UR5eKinematics | None = None, seed: int = 0) -> None:
        self.config = config or GoalSamplerConfig()
        self.config.validate()
        self.kinematics = kinematics or UR5eKinematics()
        self._lower = np.asarray(self.config.sampling_lower, dtype=np.float64)
        self._upper = np.asarray(self.config.sampling_upper, dtype=np.float64)
        self.rng = np.random.default_rng(seed)

    def is_valid(self, q: np.ndarray) -> bool:
        """True when every checked frame clears the table by ``min_clearance``."""
        floor = self.config.table_height + self.config.min_clearance
        return bool(np.all(self.kinematics.frame_heights(q) >= floor))

    def sample(self, accept: Callable[[np.ndarray], bool] | None = None) -> Goal:
        """One goal; with ``accept``, one whose joint angles it accepts (e.g.
        ``on_first_branch``), drawn by rejection from the same box.

        Raises RuntimeError if ``max_tries`` draws all hit the table or were refused."""
        for _ in range(self.config.max_tries):
            q = self.rng.uniform(self._lower, self._upper)
            if self.config.wrist_coupling:
                q = couple_wrist(q, rule=self.config.wrist_coupling_rule)
            if (accept is None or accept(q)) and self.is_valid(q):
                pose = self.kinematics.fk(q)
                return Goal(q, pose.position, pose.quat_xyzw)
        refused = "" if accept is None else f" or refused by {getattr(accept, '__name__', accept)}"
        raise RuntimeError(
            f"no valid goal in {self.config.max_tries} draws: the sampling box "
            f"{self._lower.tolist()}..{self._upper.tolist()} is (nearly) all below the "
            f"table{refused}")
