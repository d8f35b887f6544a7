"""Vectorized rotation conversions (numpy), all batched over leading axes.

Conventions: quaternions are xyzw (ROS order); roll-pitch-yaw is the URDF/ROS fixed-axis
convention R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) xyzw."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (..., 3) rad of quaternions (..., 4) xyzw; pitch in [-pi/2, pi/2]."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:  # the per-step path: scalar math is ~10x faster than ufuncs on 4 numbers
        x, y, z, w = q.tolist()
        return np.array([
            math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x)))),
            math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        ])
    x, y, z, w = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], -1)


def rpy_to_quat(rpy: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) xyzw, qw >= 0, of roll-pitch-yaw angles (..., 3)."""
    r, p, y = np.moveaxis(np.asarray(rpy, dtype=np.float64) / 2.0, -1, 0)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    q = np.stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ], -1)
    return canonical_quat(q)


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """Quaternions with the sign fixed so that qw >= 0 (q and -q are one rotation)."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., 3:4] < 0, -q, q)


def geodesic_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Angle (...,) rad in [0, pi] of the rotation taking q1 to q2 (xyzw, unit)."""
    dot = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
