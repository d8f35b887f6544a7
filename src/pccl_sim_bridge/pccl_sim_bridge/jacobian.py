"""The UR5e's geometric Jacobian of tool0 in ``base_link``, from the DH chain, batched.

Why here and why closed form: resolved-rate motion (damped least squares) needs J(q) at
every control step and, for the learner's Jacobian-step inputs, for every sampled replay
transition (hundreds per update). Finite differences of FK cost seven FK evaluations a
Jacobian; the DH chain gives every joint axis and origin in one pass, for a whole batch at
once in numpy. The same model as ``analytic_ik.fk_dh`` (which the tests tie to Pinocchio
on the shipped URDF), so the Jacobian and the arm's FK cannot drift apart.
"""

from __future__ import annotations

import numpy as np

from pccl_msgs_py.contract import NUM_JOINTS
from pccl_sim_bridge.analytic_ik import (
    BASE_LINK_FROM_DH_BASE,
    DH_A,
    DH_ALPHA,
    DH_D,
    TOOL0_FROM_DH_FLANGE,
    dh_link_transforms,
)


def tool_jacobian(q: np.ndarray) -> np.ndarray:
    """(..., 6, 6) geometric Jacobian of tool0 in ``base_link`` for joints ``q`` (..., 6).

    Rows 0-2 map joint rates to the tool origin's linear velocity (m/s per rad/s), rows 3-5
    to its angular velocity (rad/s), both in ``base_link``. In standard DH, joint i turns
    about the z axis of frame i-1, so column i is (z x (p_tool - p), z) of that frame.
    """
    q = np.asarray(q, dtype=np.float64)
    frame = np.broadcast_to(BASE_LINK_FROM_DH_BASE, (*q.shape[:-1], 4, 4))
    axes, origins = [], []
    for i in range(NUM_JOINTS):
        axes.append(frame[..., :3, 2])
        origins.append(frame[..., :3, 3])
        frame = frame @ dh_link_transforms(q[..., i], DH_A[i], DH_D[i], DH_ALPHA[i])
    tool = (frame @ TOOL0_FROM_DH_FLANGE)[..., :3, 3]
    z = np.stack(axes, axis=-1)  # (..., 3, 6)
    p = np.stack(origins, axis=-1)
    linear = np.cross(z, tool[..., :, None] - p, axis=-2)
    return np.concatenate([linear, z], axis=-2)


def damped_least_squares(jacobian: np.ndarray, error: np.ndarray, damping: float
                         ) -> np.ndarray:
    """Joint step (..., 6) that best moves the tool by ``error`` (..., 6) (position m,
    rotation vector rad), damped: argmin |J dq - e|^2 + damping^2 |dq|^2.

    The damping keeps the step bounded near singularities (wrist_2 = 0, the wrist centre on
    the shoulder axis, the elbow straight), where the plain inverse blows up.
    """
    if not damping > 0:
        raise ValueError(f"damping must be > 0, got {damping}")
    jt = np.swapaxes(jacobian, -1, -2)
    lhs = jacobian @ jt + damping**2 * np.eye(6)
    return (jt @ np.linalg.solve(lhs, error[..., None]))[..., 0]
