"""How every simulated arm limits a command: the per-step maximum first, then the joint limits.

Shared by the MuJoCo simulator and the batched kinematic arms, and free of MuJoCo.
"""

from __future__ import annotations

import numpy as np


def clamp_setpoint(setpoint: np.ndarray, increment: np.ndarray, max_step: float,
                   limits: np.ndarray) -> tuple[np.ndarray, bool, bool]:  # hot path
    """New setpoint from ``increment`` (6,), or (k, 6) rows: cut to +-max_step, then into
    ``limits`` (6, 2).

    Returns (setpoint, step_clamped, limit_clamped). Limits clamp, never wrap: an elbow at
    3.1 asked for +0.2 stops at pi, it does not jump to -pi.
    """
    cut = np.minimum(np.maximum(increment, -max_step), max_step)
    raw = setpoint + cut
    clamped = np.minimum(np.maximum(raw, limits[:, 0]), limits[:, 1])
    return clamped, bool((cut != increment).any()), bool((clamped != raw).any())
