"""The DH-chain Jacobian against finite differences of the arm's FK, and the damped step."""

from __future__ import annotations

import numpy as np
import pytest

from pccl_msgs_py.contract import POSITION_LIMITS
from pccl_sim_bridge.analytic_ik import fk_dh
from pccl_sim_bridge.jacobian import damped_least_squares, tool_jacobian
from pccl_sim_bridge.kinematics import UR5eKinematics


def numeric_jacobian(q: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """Central differences of Pinocchio's FK (an independent model): linear velocity from
    the origin, angular velocity from the skew part of dR R^T."""
    kin = UR5eKinematics()
    out = np.empty((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        plus, minus = kin.fk(q + dq), kin.fk(q - dq)
        out[:3, i] = (plus.position - minus.position) / (2 * h)
        d_rot = (plus.rotation - minus.rotation) / (2 * h) @ kin.fk(q).rotation.T
        out[3:, i] = [d_rot[2, 1], d_rot[0, 2], d_rot[1, 0]]
    return out


def random_joints(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1],
                                               (n, 6))


def test_jacobian_matches_finite_differences_of_pinocchio_fk() -> None:
    for q in random_joints(20):
        np.testing.assert_allclose(tool_jacobian(q), numeric_jacobian(q), atol=2e-6)


def test_batched_jacobian_equals_one_at_a_time() -> None:
    qs = random_joints(30, seed=1).reshape(5, 6, 6)  # any leading shape
    batch = tool_jacobian(qs)
    assert batch.shape == (5, 6, 6, 6)
    for idx in np.ndindex(5, 6):
        np.testing.assert_allclose(batch[idx], tool_jacobian(qs[idx]), rtol=0, atol=1e-14)


def test_the_base_joint_turns_the_tool_about_the_vertical() -> None:
    """Column 0: shoulder_pan's axis is base_link's z, so the tool moves tangentially."""
    q = random_joints(1, seed=2)[0]
    j = tool_jacobian(q)
    np.testing.assert_allclose(j[3:, 0], [0.0, 0.0, 1.0], atol=1e-12)
    tool = fk_dh(q)[:3, 3]
    np.testing.assert_allclose(j[:3, 0], np.cross([0.0, 0.0, 1.0], tool), atol=1e-12)


def test_a_damped_step_moves_the_tool_by_a_small_error() -> None:
    """Away from singularities and with little damping, J dq reproduces the asked error."""
    rng = np.random.default_rng(3)
    checked = 0
    for q in random_joints(20, seed=3):
        j = tool_jacobian(q)
        if np.linalg.svd(j, compute_uv=False).min() < 0.05:
            continue  # near a singularity the damping rightly refuses the full step
        error = rng.normal(size=6) * 1e-3
        step = damped_least_squares(j, error, damping=1e-4)
        np.testing.assert_allclose(j @ step, error, atol=1e-8)
        checked += 1
    assert checked >= 10


def test_damping_bounds_the_step_at_a_singularity() -> None:
    """wrist_2 = 0 aligns wrist_1 and wrist_3: the plain inverse does not exist; the damped
    step stays finite and within |e| / (2 damping) (the bound of J^T (J J^T + l^2)^-1)."""
    q = np.array([0.3, -1.2, 1.0, -1.0, 0.0, 0.4])
    j = tool_jacobian(q)
    assert np.linalg.svd(j, compute_uv=False).min() < 1e-9
    error = np.array([0.0, 0.0, 0.0, 0.1, 0.05, 0.0])
    step = damped_least_squares(j, error, damping=0.05)
    assert np.all(np.isfinite(step))
    assert np.linalg.norm(step) <= np.linalg.norm(error) / (2 * 0.05) + 1e-12


@pytest.mark.parametrize("damping", [0.0, -0.1, float("nan")])
def test_non_positive_damping_is_refused(damping: float) -> None:
    with pytest.raises(ValueError, match="damping must be > 0"):
        damped_least_squares(np.eye(6), np.zeros(6), damping)
