"""Reachable goal poses: uniform joint angles within sampling limits -> FK.

Sampling in joint space (the paper's recipe) guarantees every goal is reachable. With the
wrist coupling on, wrist_1 follows shoulder_lift and elbow as in the paper's action
equation, so goals have the same fixed tool roll that the coupled policy can reach.
Poses whose forearm, wrist or tool would be below the table plane are rejected.
Pinocchio FK, no MuJoCo.

Uniform joint angles rarely point the tool straight down or sideways, the two approaches a
grasp or push planner asks for first. With ``top_down_fraction`` / ``side_fraction`` (the
any-pose task, wrist coupling off) that share of goals keeps the position of a uniform
joint draw but takes a grasp orientation: the tool's approach axis (tool0 z) within
``approach_cone`` of straight down, or of horizontal pointing away from the base (within
45 degrees of the radial direction), with a uniform roll about it. The closed-form IK
(``pccl_sim_bridge.analytic_ik``) then finds the joint vector inside the sampling box
nearest the drawn one; a pose with none, or only ones that hit the table, is drawn again.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pccl_agent.task.wrist import WRIST_COUPLING_RULES, couple_wrist
from pccl_msgs_py.contract import NUM_JOINTS, POSITION_LIMITS
from pccl_sim_bridge.analytic_ik import ik_within_limits
from pccl_sim_bridge.kinematics import UR5eKinematics, canonical_quat_xyzw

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
    top_down_fraction: float = 0.0
    """Share of goals whose tool approach axis points down (within ``approach_cone``): a
    top-down grasp. Needs the wrist coupling off (a coupled wrist cannot take them)."""
    side_fraction: float = 0.0
    """Share of goals whose approach axis is horizontal (within ``approach_cone``) and
    points away from the base: a side grasp or a push."""
    approach_cone: float = math.radians(15.0)
    """How far (rad) a top-down or side goal's approach axis may tilt from the ideal."""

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
        fractions = (self.top_down_fraction, self.side_fraction)
        if not all(math.isfinite(f) and f >= 0.0 for f in fractions) or sum(fractions) > 1.0:
            raise ValueError("top_down_fraction and side_fraction must be >= 0 with a sum "
                             f"<= 1, got {self.top_down_fraction} and {self.side_fraction}")
        if sum(fractions) > 0 and self.wrist_coupling:
            raise ValueError("top-down and side goals need goals.wrist_coupling false: a "
                             "coupled wrist_1 cannot point the tool down or sideways freely")
        if not 0.0 <= self.approach_cone <= math.pi / 2:
            raise ValueError(f"approach_cone must lie in [0, pi/2], got {self.approach_cone}")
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
        cfg = self.config
        for _ in range(cfg.max_tries):
            q = self.rng.uniform(self._lower, self._upper)
            if cfg.wrist_coupling:
                q = couple_wrist(q, rule=cfg.wrist_coupling_rule)
            kind = self.rng.random() if cfg.top_down_fraction + cfg.side_fraction > 0 else 1.0
            if kind < cfg.top_down_fraction + cfg.side_fraction:
                q = self._with_approach(q, top_down=kind < cfg.top_down_fraction)
                if q is None:
                    continue
            if (accept is None or accept(q)) and self.is_valid(q):
                pose = self.kinematics.fk(q)
                return Goal(q, pose.position, pose.quat_xyzw)
        refused = "" if accept is None else f" or refused by {getattr(accept, '__name__', accept)}"
        raise RuntimeError(
            f"no valid goal in {self.config.max_tries} draws: the sampling box "
            f"{self._lower.tolist()}..{self._upper.tolist()} is (nearly) all below the "
            f"table{refused}")

    def _with_approach(self, q: np.ndarray, top_down: bool) -> np.ndarray | None:
        """The joint vector (inside the sampling box, nearest ``q``) that puts the tool where
        ``q`` does with a top-down or side approach, or None if the box has none."""
        position = self.kinematics.fk(q).position
        cone = self.config.approach_cone
        tilt = cone * math.sqrt(self.rng.random())  # uniform over the cone's cap
        heading = self.rng.uniform(-PI, PI)
        if top_down:
            axis = np.array([math.sin(tilt) * math.cos(heading),
                             math.sin(tilt) * math.sin(heading), -math.cos(tilt)])
        else:
            azimuth = math.atan2(position[1], position[0]) + self.rng.uniform(-PI / 4, PI / 4)
            elevation = self.rng.uniform(-cone, cone)
            axis = np.array([math.cos(elevation) * math.cos(azimuth),
                             math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        rotation = _frame_with_z(axis, roll=self.rng.uniform(-PI, PI))
        box = np.stack([self._lower, self._upper], axis=1)
        solutions = ik_within_limits(position, canonical_quat_xyzw(rotation), nearest_to=q,
                                     limits=box)
        return solutions[0] if len(solutions) else None


def _frame_with_z(z_axis: np.ndarray, roll: float) -> np.ndarray:
    """A rotation matrix whose z column is ``z_axis`` (unit), turned by ``roll`` about it."""
    z = z_axis / np.linalg.norm(z_axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    return np.column_stack([c * x + s * y, -s * x + c * y, z])


GRASP_APPROACHES: dict[str, dict[str, float]] = {"top-down": {"top_down_fraction": 1.0},
                                                 "side": {"side_fraction": 1.0}}
"""The two approaches a grasp or push planner asks for first, as sampler settings."""


def grasp_goals(count: int, seed: int,
                kinematics: UR5eKinematics | None = None) -> dict[str, list[Goal]]:
    """``count`` goals of each approach in ``GRASP_APPROACHES`` (all six joints free),
    approach i drawn with seed ``seed + i``: what ``examples/grasp_client.py`` sends and
    ``research.grasp_eval`` reaches."""
    out = {}
    for offset, (approach, fractions) in enumerate(GRASP_APPROACHES.items()):
        sampler = GoalSampler(GoalSamplerConfig(wrist_coupling=False, **fractions),
                              kinematics, seed=seed + offset)
        out[approach] = [sampler.sample() for _ in range(count)]
    return out
