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


GIMBAL_LOCK_SIN = 1.0 - 1e-12
"""Beyond this |sin(pitch)| roll and yaw are not separable; yaw is set to 0 and the whole
rotation about the vertical goes into roll, so the angles still encode the rotation (the
paper's start pose sits exactly at pitch = pi/2)."""


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (..., 3) rad of quaternions (..., 4) xyzw; pitch in [-pi/2, pi/2]."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:  # the per-step path: scalar math is ~10x faster than ufuncs on 4 numbers
        x, y, z, w = q.tolist()
        sin_pitch = 2 * (w * y - z * x)
        if abs(sin_pitch) >= GIMBAL_LOCK_SIN:
            sign = 1.0 if sin_pitch > 0 else -1.0
            roll = math.atan2(sign * 2 * (x * y - z * w), 1 - 2 * (x * x + z * z))
            return np.array([roll, sign * math.pi / 2, 0.0])
        return np.array([
            math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            math.asin(sin_pitch),
            math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        ])
    x, y, z, w = np.moveaxis(q, -1, 0)
    sin_pitch = np.clip(2 * (w * y - z * x), -1.0, 1.0)
    locked = np.abs(sin_pitch) >= GIMBAL_LOCK_SIN
    sign = np.sign(sin_pitch)
    roll = np.where(locked,
                    np.arctan2(sign * 2 * (x * y - z * w), 1 - 2 * (x * x + z * z)),
                    np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.where(locked, sign * np.pi / 2, np.arcsin(sin_pitch))
    yaw = np.where(locked, 0.0, np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return np.stack([roll, pitch, yaw], -1)


def rpy_to_quat(rpy: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) xyzw, qw >= 0, of roll-pitch-yaw angles (..., 3)."""
    rpy = np.asarray(rpy, dtype=np.float64)
    if rpy.ndim == 1:  # the per-step path, as in quat_to_rpy
        r, p, y = (angle / 2.0 for angle in rpy.tolist())
        cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
        cy, sy = math.cos(y), math.sin(y)
        xyzw = [sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy]
        return np.array([-v for v in xyzw] if xyzw[3] < 0 else xyzw)
    r, p, y = np.moveaxis(rpy / 2.0, -1, 0)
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
    """Angle (...,) rad in [0, pi] of the rotation taking q1 to q2 (xyzw, unit).

    4 atan2(|q1 - q2|, |q1 + q2|) with q2's sign matched to q1: exact to ~1e-16 near zero,
    where 2 acos(|q1 . q2|) loses half the digits (~3e-8 rad for identical poses).
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    sign = np.where(np.sum(q1 * q2, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    q2 = sign * q2
    return 4.0 * np.arctan2(np.linalg.norm(q1 - q2, axis=-1), np.linalg.norm(q1 + q2, axis=-1))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
