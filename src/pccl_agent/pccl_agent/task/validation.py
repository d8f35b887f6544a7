"""Is a goal pose one the arm may be sent to? ROS-free checks with a reason a user can act on.

``serve`` runs every goal from ``pccl/goal`` through ``GoalValidator.check`` before the arm
moves; a goal that fails is answered with the reason and never reaches the policy. The
checks, in order:

1. **frame**: the pose must be in ``base_link`` (this stack does no TF lookups: transform
   the pose before sending it);
2. **finite**: no NaN or inf in position or orientation;
3. **unit quaternion**: norm within ``quat_norm_tolerance`` of 1 (the same tolerance as
   ``pccl_msgs_py.conversions.pose_from_msg``); a nearly unit one is renormalised;
4. **workspace** (every violation is listed, not just the first):

   - *reach*: tool0's distance from the shoulder centre (where the shoulder_pan and
     shoulder_lift axes cross, 0.1625 m above base_link) must lie in
     ``[min_reach, max_reach]``. Both bounds come from the kinematics, not from a data sheet:
     that distance depends only on the elbow and the first two wrist joints (pan and lift
     turn about axes through the centre, wrist_3 turns tool0 about itself), so it is the
     minimum and maximum of FK over those three joints within their limits, found by a grid
     search refined around the extremes. For the shipped UR5e: ~0.969 m outer radius
     (UR's "850 mm reach" is measured to the wrist, not to tool0), and a few cm inner radius.
     ``reach_margin`` shrinks the outer radius (a stretched arm is singular).
   - *table*: tool0 and the wrist centre (the wrist_2 axis point 0.0996 m behind the flange,
     along the goal's tool z axis) must be ``min_clearance`` above ``table_height``. Defaults
     are the run's goal sampler settings, so a goal the policy can be asked to reach clears
     the table as its training goals did.
   - *box* (optional): the position must lie in ``[box_lower, box_upper]`` (x, y, z in
     base_link), a tighter cell a deployment may configure.

   - *tool axis* (with ``max_tool_axis_tilt``): tool0's z axis may tilt at most that far
     out of the horizontal plane. ``serve`` sets it to epsilon for a policy trained with the
     planar wrist coupling, whose arm keeps that axis horizontal everywhere.

Passing these checks is necessary, not sufficient: the shell ignores self-collision, and a
policy trained with the wrist coupling reaches only orientations with the coupled wrist_1
(for the paper's rule no simple test exists: its first branch tilts the axis). Such a goal
is still attempted and ends with the step budget exhausted (a WARN result).
No MuJoCo and no ROS here; the kinematics are Pinocchio's.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pccl_msgs_py.contract import BASE_FRAME, JOINT_NAMES
from pccl_sim_bridge.kinematics import UR5eKinematics

QUAT_NORM_TOLERANCE = 1e-3
"""How far from 1 a goal quaternion's norm may be (= conversions.QUAT_NORM_TOLERANCE)."""

_REACH_GRID = 25
"""Grid points per joint of the coarse reach search (elbow, wrist_1, wrist_2)."""
_REFINE_GRID = 7
"""Grid points per joint of each refinement, over two coarse cells around the extreme."""
_REACH_REFINEMENTS = 5


@dataclass
class WorkspaceConfig:
    """Where goals may lie, beyond what the kinematics allow; one field per CLI flag."""

    table_height: float = 0.0
    """Height of the table plane in base_link (m); default: the goal sampler's."""
    min_clearance: float = 0.05
    """tool0 and the wrist centre must be this far above the table (m)."""
    reach_margin: float = 0.0
    """Shrink the outer reach radius by this much (m), away from the stretched singularity."""
    box_lower: tuple[float, ...] = ()
    """Optional lower corner (x, y, z) m of an allowed box in base_link; () = no box."""
    box_upper: tuple[float, ...] = ()
    """Optional upper corner (x, y, z) m; given together with ``box_lower``."""
    quat_norm_tolerance: float = QUAT_NORM_TOLERANCE
    """Largest accepted |norm - 1| of the orientation quaternion."""
    frame_id: str = BASE_FRAME
    """The only frame goals are accepted in."""
    max_tool_axis_tilt: float = math.inf
    """Largest angle (rad) tool0's z axis may tilt out of the horizontal plane. An arm with
    the planar wrist coupling keeps that axis exactly horizontal, so a goal tilted by more
    than epsilon is at least that far (geodesic angle) from every orientation it can reach:
    ``serve`` sets this to its epsilon for such policies. inf = no check."""

    def validate(self) -> WorkspaceConfig:
        """Raise ValueError naming the first invalid field; returns self."""
        for name in ("table_height", "min_clearance", "reach_margin", "quat_norm_tolerance"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if self.reach_margin < 0:
            raise ValueError(f"reach_margin must be >= 0, got {self.reach_margin}")
        if not 0 < self.quat_norm_tolerance < 1:
            raise ValueError(f"quat_norm_tolerance must be in (0, 1), got "
                             f"{self.quat_norm_tolerance}")
        if bool(self.box_lower) != bool(self.box_upper):
            raise ValueError("box_lower and box_upper must be given together")
        if self.box_lower:
            lower = np.asarray(self.box_lower, dtype=np.float64)
            upper = np.asarray(self.box_upper, dtype=np.float64)
            if lower.shape != (3,) or upper.shape != (3,):
                raise ValueError("box_lower and box_upper must be 3 values (x, y, z)")
            if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
                raise ValueError("box_lower and box_upper must be finite")
            if np.any(lower > upper):
                raise ValueError(f"box_lower {lower.tolist()} must be <= box_upper "
                                 f"{upper.tolist()} on every axis")
        if not self.frame_id:
            raise ValueError("frame_id must not be empty")
        if not self.max_tool_axis_tilt >= 0:  # also refuses NaN
            raise ValueError(f"max_tool_axis_tilt must be >= 0, got {self.max_tool_axis_tilt}")
        return self


@dataclass(frozen=True)
class ReachEnvelope:
    """The spherical shell tool0 can reach, from the kinematics."""

    shoulder: np.ndarray  # (3,) m, the shoulder centre in base_link
    min_reach: float  # m
    max_reach: float  # m
    wrist_offset: np.ndarray  # (3,) m, the wrist centre in the tool0 frame


@dataclass(frozen=True)
class GoalCheck:
    """The verdict on one goal."""

    ok: bool
    reason: str
    """Empty when ``ok``; otherwise why the goal was refused, in one sentence or a list."""
    position: np.ndarray | None = None  # (3,) m, set when ok
    quat_xyzw: np.ndarray | None = None  # (4,) unit, set when ok

    @property
    def pose7(self) -> np.ndarray:
        """position + quaternion (7,) of an accepted goal."""
        if not self.ok:
            raise ValueError(f"a refused goal has no pose: {self.reason}")
        return np.concatenate([self.position, self.quat_xyzw])


def tool_axis_tilt(quat_xyzw: np.ndarray) -> float:
    """Angle (rad) between tool0's z axis and the horizontal plane, for a unit quaternion:
    asin of the axis's vertical component, R[2, 2] = 1 - 2 (x^2 + y^2)."""
    x, y = float(quat_xyzw[0]), float(quat_xyzw[1])
    return math.asin(min(1.0, abs(1.0 - 2.0 * (x * x + y * y))))


def reach_envelope(kinematics: UR5eKinematics) -> ReachEnvelope:
    """Shoulder centre, inner and outer reach radius of tool0, and the wrist offset."""
    model = kinematics.model
    data = model.createData()
    tool_id = model.getFrameId("tool0")
    lift = model.getJointId(JOINT_NAMES[1])
    wrist_2 = model.getJointId(JOINT_NAMES[4])
    pin.framesForwardKinematics(model, data, np.zeros(model.nq))
    shoulder = data.oMi[lift].translation.copy()
    wrist_offset = (data.oMf[tool_id].inverse() * data.oMi[wrist_2]).translation.copy()
    # Elbow within its limits; the wrists are periodic, one turn covers them.
    limits = np.clip(kinematics.position_limits[2:5], -math.pi, math.pi)

    def distance(q345: np.ndarray) -> float:
        q = np.zeros(model.nq)
        q[2:5] = q345
        pin.framesForwardKinematics(model, data, q)
        return float(np.linalg.norm(data.oMf[tool_id].translation - shoulder))

    axes = [np.linspace(a, b, _REACH_GRID) for a, b in limits]
    grid = [np.array(q345) for q345 in itertools.product(*axes)]
    values = np.array([distance(q345) for q345 in grid])

    def refine(q: np.ndarray, best: float, sign: float) -> float:
        cell = (limits[:, 1] - limits[:, 0]) / (_REACH_GRID - 1)
        for _ in range(_REACH_REFINEMENTS):
            lo, hi = np.maximum(q - cell, limits[:, 0]), np.minimum(q + cell, limits[:, 1])
            for q345 in itertools.product(*(np.linspace(a, b, _REFINE_GRID)
                                            for a, b in zip(lo, hi, strict=True))):
                value = distance(np.array(q345))
                if sign * value > sign * best:
                    best, q = value, np.array(q345)
            cell = 2 * cell / (_REFINE_GRID - 1)
        return best

    lo_i, hi_i = int(np.argmin(values)), int(np.argmax(values))
    min_reach = refine(grid[lo_i], float(values[lo_i]), -1.0)
    max_reach = refine(grid[hi_i], float(values[hi_i]), 1.0)
    return ReachEnvelope(shoulder, min_reach, max_reach, wrist_offset)


class GoalValidator:
    """Checks goals against the frame, the quaternion and the arm's workspace."""

    def __init__(self, config: WorkspaceConfig | None = None,
                 kinematics: UR5eKinematics | None = None,
                 envelope: ReachEnvelope | None = None) -> None:
        self.config = (config or WorkspaceConfig()).validate()
        self.envelope = envelope or reach_envelope(kinematics or UR5eKinematics())
        self._box = (np.asarray(self.config.box_lower, dtype=np.float64),
                     np.asarray(self.config.box_upper, dtype=np.float64)) \
            if self.config.box_lower else None

    @property
    def max_reach(self) -> float:
        """Outer radius (m) a goal may be from the shoulder centre, after the margin."""
        return self.envelope.max_reach - self.config.reach_margin

    def check(self, frame_id: str, position: object, quat_xyzw: object) -> GoalCheck:
        """The verdict on a goal pose given as plain values (position (3,), quat xyzw (4,))."""
        cfg = self.config
        if frame_id != cfg.frame_id:
            shown = f"'{frame_id}'" if frame_id else "empty"
            return GoalCheck(False, f"frame_id {shown} is not '{cfg.frame_id}': this stack does "
                                    f"no TF lookups, transform the goal into '{cfg.frame_id}'")
        try:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            quat = np.asarray(quat_xyzw, dtype=np.float64).reshape(4)
        except (TypeError, ValueError):
            return GoalCheck(False, "the goal needs a position (x, y, z) and a quaternion "
                                    "(x, y, z, w)")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(quat))):
            return GoalCheck(False, f"non-finite values in position {p.tolist()} or "
                                    f"orientation {quat.tolist()}")
        norm = math.hypot(*quat.tolist())  # no overflow warning for huge components
        if abs(norm - 1.0) > cfg.quat_norm_tolerance:
            return GoalCheck(False, f"orientation quaternion has norm {norm:.6f}, not 1 (within "
                                    f"{cfg.quat_norm_tolerance:g})")
        if abs(norm - 1.0) > 1e-12:  # keep an exactly-unit quaternion bit-identical
            quat = quat / norm
        problems = self.workspace_problems(p, quat)
        if problems:
            return GoalCheck(False, "outside the workspace: " + "; ".join(problems))
        return GoalCheck(True, "", p, quat)

    def workspace_problems(self, position: np.ndarray, quat_xyzw: np.ndarray) -> list[str]:
        """Every workspace rule the pose (position (3,), unit quat (4,)) breaks, as text."""
        cfg, env = self.config, self.envelope
        problems = []
        r = math.dist(position.tolist(), env.shoulder.tolist())
        if r > self.max_reach + 1e-9:
            problems.append(f"{r:.3f} m from the shoulder centre, beyond the arm's reach of "
                            f"{self.max_reach:.3f} m")
        elif r < env.min_reach - 1e-9:
            problems.append(f"{r:.3f} m from the shoulder centre, inside the arm's inner "
                            f"reach limit of {env.min_reach:.3f} m")
        floor = cfg.table_height + cfg.min_clearance
        if position[2] < floor:
            problems.append(f"tool0 at z = {position[2]:.3f} m is below the table "
                            f"(z = {cfg.table_height:g} m) plus the {cfg.min_clearance:g} m "
                            "clearance")
        else:
            rotation = pin.Quaternion(quat_xyzw[3], *quat_xyzw[:3]).toRotationMatrix()
            wrist_z = float(position[2] + rotation[2] @ env.wrist_offset)
            if wrist_z < floor:
                problems.append(f"the wrist centre would be at z = {wrist_z:.3f} m, below the "
                                f"table (z = {cfg.table_height:g} m) plus the "
                                f"{cfg.min_clearance:g} m clearance: the tool points up too "
                                "close to the table")
        tilt = tool_axis_tilt(quat_xyzw)
        if tilt > cfg.max_tool_axis_tilt + 1e-9:
            problems.append(f"tool0's z axis tilts {tilt:.3f} rad out of the horizontal plane, "
                            f"more than {cfg.max_tool_axis_tilt:g}: this policy's arm (planar "
                            "wrist coupling) keeps that axis horizontal, so the orientation "
                            "error could not get below the tilt")
        if self._box is not None:
            lower, upper = self._box
            if np.any(position < lower) or np.any(position > upper):
                problems.append(f"position {np.round(position, 4).tolist()} is outside the "
                                f"configured box {lower.tolist()}..{upper.tolist()}")
        return problems
