"""The paper's wrist coupling: wrist_1 set from shoulder_lift and elbow, so the tool roll stays
fixed. A rule of the task (the paper's restricted setting), applied to actions and to goals.
"""

from __future__ import annotations

import math

import numpy as np

from pccl_msgs_py.contract import POSITION_LIMITS

PI = math.pi


def paper_wrist_1(shoulder_lift: float | np.ndarray, elbow: float | np.ndarray
                  ) -> float | np.ndarray:
    """wrist_1 from the paper's action equation (its a_4), applied to joint angles.

    a_4 = -pi - a_2 if |pi/2 + a_2| + a_3 >= pi, else -a_3 - a_2. The ``else`` branch keeps
    shoulder_lift + elbow + wrist_1 = 0, so the wrist_1 axis (and the tool roll) stays fixed;
    note the paper's first branch is discontinuous with it where the condition flips.
    """
    if np.ndim(shoulder_lift) == 0 and np.ndim(elbow) == 0:  # per-step path: plain floats
        lift_f, elbow_f = float(shoulder_lift), float(elbow)
        return -PI - lift_f if abs(PI / 2 + lift_f) + elbow_f >= PI else -elbow_f - lift_f
    lift = np.asarray(shoulder_lift, dtype=np.float64)
    elb = np.asarray(elbow, dtype=np.float64)
    out = np.where(np.abs(PI / 2 + lift) + elb >= PI, -PI - lift, -elb - lift)
    return float(out) if out.ndim == 0 else out


def on_first_branch(joints: np.ndarray) -> bool | np.ndarray:
    """Whether joint vectors (..., 6) lie where the paper's coupling takes its first branch
    (|pi/2 + shoulder_lift| + elbow >= pi, wrist_1 = -pi - shoulder_lift).

    Those poses (~9 % of the default sampling box, ~4-5 % of the goals that clear the
    table: the elbow folded past pi/2 with the upper arm near horizontal) are reached only
    across the coupling's jump. A bool for one vector, an array of bools for several."""
    joints = np.asarray(joints, dtype=np.float64)
    out = np.abs(PI / 2 + joints[..., 1]) + joints[..., 2] >= PI
    return bool(out) if out.ndim == 0 else out


WRIST_COUPLING_RULES = ("paper", "planar")
"""How a coupled wrist_1 follows shoulder_lift and elbow: 'paper' is the paper's action
equation (two branches, see ``paper_wrist_1``); 'planar' is its second branch everywhere,
wrist_1 = -shoulder_lift - elbow, which keeps the wrist_1 axis, and so the tool roll, fixed
as the paper's text describes ("always vertical to the ground") and has no jump."""


def planar_wrist_1(shoulder_lift: float | np.ndarray, elbow: float | np.ndarray
                   ) -> float | np.ndarray:
    """wrist_1 that keeps shoulder_lift + elbow + wrist_1 = 0 (the 'planar' rule)."""
    if np.ndim(shoulder_lift) == 0 and np.ndim(elbow) == 0:  # per-step path: plain floats
        return -float(elbow) - float(shoulder_lift)
    return -np.asarray(elbow, dtype=np.float64) - np.asarray(shoulder_lift, dtype=np.float64)


def coupled_wrist_1(shoulder_lift: float | np.ndarray, elbow: float | np.ndarray,
                    rule: str = "paper") -> float | np.ndarray:
    """wrist_1 of the coupling ``rule`` (one of WRIST_COUPLING_RULES), before clamping."""
    if rule == "paper":
        return paper_wrist_1(shoulder_lift, elbow)
    if rule == "planar":
        return planar_wrist_1(shoulder_lift, elbow)
    raise ValueError(f"wrist coupling rule must be one of {WRIST_COUPLING_RULES}, got '{rule}'")


def couple_wrist(q: np.ndarray, limits: np.ndarray = POSITION_LIMITS,
                 rule: str = "paper") -> np.ndarray:
    """``q`` (..., 6) with wrist_1 set by the coupling ``rule``, clamped to its limits."""
    q = np.array(q, dtype=np.float64, copy=True)
    q[..., 3] = np.clip(coupled_wrist_1(q[..., 1], q[..., 2], rule), limits[3, 0],
                        limits[3, 1])
    return q
