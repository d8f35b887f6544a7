"""Rotation conversions: round trips, the short way round, batching."""

from __future__ import annotations

import math

import numpy as np

from pccl_agent.task.rotations import (
    canonical_quat,
    geodesic_angle,
    quat_to_matrix,
    quat_to_rpy,
    rpy_to_quat,
    wrap_angle,
)


def _random_quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_rpy_round_trip_gives_the_same_rotation() -> None:
    q = _random_quats(200)
    back = rpy_to_quat(quat_to_rpy(q))
    np.testing.assert_allclose(quat_to_matrix(back), quat_to_matrix(q), atol=1e-9)


def test_matrices_are_rotations() -> None:
    r = quat_to_matrix(_random_quats(50, seed=1))
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_canonical_quats_have_nonnegative_w_and_the_same_rotation() -> None:
    q = _random_quats(100, seed=2)
    c = canonical_quat(q)
    assert np.all(c[..., 3] >= 0)
    np.testing.assert_allclose(quat_to_matrix(c), quat_to_matrix(q), atol=1e-12)


def test_geodesic_angle_ignores_the_sign_and_measures_a_known_turn() -> None:
    q = _random_quats(20, seed=3)
    np.testing.assert_allclose(geodesic_angle(q, -q), 0.0, atol=1e-7)
    identity = np.array([0.0, 0.0, 0.0, 1.0])
    quarter_z = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    assert math.isclose(float(geodesic_angle(identity, quarter_z)), math.pi / 2, abs_tol=1e-12)


def test_wrap_angle_lands_in_minus_pi_to_pi() -> None:
    a = np.linspace(-20, 20, 401)
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w <= math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
