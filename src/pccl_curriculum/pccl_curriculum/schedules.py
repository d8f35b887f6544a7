"""Precision schedules: the success threshold epsilon as a function of the training epoch.

The paper's PCCL curriculum starts with a loose success threshold ``e0`` (easy goals, dense
successes for HER and the critic to learn from) and tightens it to the final precision
``em`` over ``decay_epochs`` (the paper's ``s``) epochs:

    eps(k) = em + ((s - k) / s) ** alpha * (e0 - em)    for 0 <= k <= s, then em.

Every schedule here is written as ``eps(k) = em + w(k) * (e0 - em)`` with a weight ``w`` that
falls from 1 at ``k = 0`` to 0 at ``k = s`` and stays 0 after. That one form gives all kinds
the same guarantees, exactly and not just up to rounding: ``eps(0) == e0`` (except
``constant``), ``eps(s) == em``, ``eps(k > s) == em``, and ``eps`` never increases with ``k``.

The ``adaptive`` kind is not a function of the epoch alone: it tightens epsilon by
``adaptive_factor`` whenever the training episodes of the last ``adaptive_window`` epochs at
the current epsilon succeeded at least ``adaptive_target`` of the time (no extra evaluation
episodes), never below ``em``; so eps(k) is a function of the success rates of epochs
0..k-1, which the caller passes (``epsilon_at(config, k, successes)``). It is monotone
non-increasing and bounded in [em, e0] by construction.

This module is ROS-free on purpose (the trainer and the plots use it without rclpy); the
node in ``curriculum_node`` is a thin adapter over it.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

KINDS: tuple[str, ...] = ("power", "linear", "exponential", "step", "constant", "adaptive")
"""Schedule kinds ``ScheduleConfig.kind`` accepts."""
EPOCH_KINDS: tuple[str, ...] = KINDS[:-1]
"""The kinds that are a function of the epoch alone (all but adaptive)."""

EXPONENTIAL_FINAL_GAP = 0.01
"""Fraction of ``e0 - em`` the exponential schedule still has left just before ``k = s``."""


class ScheduleConfigError(ValueError):
    """An invalid ``ScheduleConfig`` field; ``field`` names it so callers can point at it."""

    def __init__(self, field: str, message: str) -> None:
        """Store the offending field's name and build a message that starts with it."""
        super().__init__(f"{field}: {message}")
        self.field = field


@dataclass
class ScheduleConfig:
    """How epsilon (the success threshold) falls from ``e0`` to ``em`` during training.

    Defaults are the paper's dense-reward setup (e0 = 0.15, s = 1000, alpha = 0.8). The
    paper does not state ``em``; 0.05 is our deliberate choice (5 cm / 0.05 rad, FetchReach's
    success threshold), the precision the task is finally judged at; results are also
    reported on the ladder 0.01 / 0.02 / 0.05 / 0.10.
    """

    kind: str = "power"
    """Schedule shape: power (the paper's), linear, exponential, step, constant or adaptive."""
    e0: float = 0.15
    """Initial precision (m and rad) at epoch 0; must be > 0 and >= em."""
    em: float = 0.05
    """Final precision (m and rad), reached at epoch decay_epochs and kept after; > 0."""
    decay_epochs: int = 1000
    """Epochs over which epsilon falls from e0 to em (the paper's s); >= 1."""
    alpha: float = 0.8
    """Exponent of the power schedule; < 1 decays slowly at first, > 1 quickly; > 0."""
    steps: int = 5
    """Number of plateaus above em in the step schedule (equal drops of (e0-em)/steps); >= 1."""
    adaptive_target: float = 0.5
    """adaptive: training success rate (over the window) that earns a tighter epsilon."""
    adaptive_window: int = 10
    """adaptive: epochs trained at one epsilon before it may tighten (their mean success is
    compared with adaptive_target); >= 1."""
    adaptive_factor: float = 0.8
    """adaptive: each tightening multiplies epsilon by this (then floors it at em); in (0, 1)."""

    def validate(self) -> ScheduleConfig:
        """Raise ScheduleConfigError naming the first invalid field; return self if valid.

        Checked eagerly (the node refuses to start) because a bad threshold would not
        crash anything: it would silently waste a multi-hour training run.
        """
        if self.kind not in KINDS:
            raise ScheduleConfigError("kind", f"unknown schedule {self.kind!r}; one of {KINDS}")
        for name in ("e0", "em", "alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScheduleConfigError(name, f"must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ScheduleConfigError(name, f"must be finite and > 0, got {value!r}")
        if self.em > self.e0:
            raise ScheduleConfigError(
                "em", f"final precision em={self.em!r} must be <= initial e0={self.e0!r}"
            )
        if not (0.0 < self.adaptive_target <= 1.0):
            raise ScheduleConfigError("adaptive_target",
                                      f"must be in (0, 1], got {self.adaptive_target!r}")
        if not (0.0 < self.adaptive_factor < 1.0):
            raise ScheduleConfigError("adaptive_factor",
                                      f"must be in (0, 1), got {self.adaptive_factor!r}")
        for name in ("decay_epochs", "steps", "adaptive_window"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ScheduleConfigError(name, f"must be an integer, got {value!r}")
            if value < 1:
                raise ScheduleConfigError(name, f"must be >= 1, got {value!r}")
        return self


def _weights(config: ScheduleConfig, k: np.ndarray) -> np.ndarray:
    """Return w(k) in [0, 1] for int64 epochs ``k >= 0``: 1 at k = 0, 0 from k = s on."""
    s = int(config.decay_epochs)
    kc = np.minimum(k, s)  # every kind is flat after s; clipping also keeps kc * steps small
    if config.kind in ("power", "linear"):
        alpha = 1.0 if config.kind == "linear" else float(config.alpha)
        return ((s - kc) / s) ** alpha
    if config.kind == "exponential":
        # exp(-rate * s) == EXPONENTIAL_FINAL_GAP: 1 % of the gap left just before s, then a
        # last drop of that 1 % at k = s so that eps(s) == em like every other kind.
        rate = math.log(1.0 / EXPONENTIAL_FINAL_GAP) / s
        return np.where(kc < s, np.exp(-rate * kc), 0.0)
    if config.kind == "step":
        n = int(config.steps)
        level = (kc * n) // s  # 0 .. n-1 before s, n at s: exact integer arithmetic
        return 1.0 - level / n
    if config.kind == "constant":
        return np.zeros(k.shape)
    if config.kind == "adaptive":
        raise ScheduleConfigError("kind", "the adaptive schedule depends on the training "
                                  "success: use epsilon_at(config, epoch, successes)")
    raise ScheduleConfigError("kind", f"unknown schedule {config.kind!r}; one of {KINDS}")


def _as_epochs(epochs: object) -> np.ndarray:
    """Return ``epochs`` as an int64 array, refusing negative or non-integral values."""
    arr = np.asarray(epochs)
    integral_floats = (
        arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.floor(arr))
    )
    if arr.dtype.kind not in "iu" and not integral_floats:
        raise ValueError(f"epochs must be integers, got dtype {arr.dtype}")
    k = arr.astype(np.int64)
    if np.any(k < 0):
        raise ValueError(f"epochs must be >= 0, got min {int(k.min())}")
    return k


def epsilon_curve(config: ScheduleConfig, epochs: np.ndarray) -> np.ndarray:
    """Return epsilon for each epoch in ``epochs`` (any shape), as float64.

    The single implementation behind ``epsilon_at`` too, so the plotted schedule and the
    one the node publishes cannot drift apart.

    Raises:
        ScheduleConfigError: ``config`` is invalid.
        ValueError: an epoch is negative or not an integer.
    """
    config.validate()
    k = _as_epochs(epochs)
    e0, em = float(config.e0), float(config.em)
    w = _weights(config, k)
    # em + w * (e0 - em) is monotone in w even after rounding; pin w == 1 to e0 exactly
    # and clip the rest to e0 (em + (e0 - em) can round one ulp above e0).
    eps = np.minimum(em + w * (e0 - em), e0)
    return np.where(w >= 1.0, e0, eps)


def adaptive_epsilons(config: ScheduleConfig, successes: Sequence[float]) -> np.ndarray:
    """Epsilon of epochs 0..n for the training success rates of epochs 0..n-1 (n + 1 values).

    eps(0) = e0; after each epoch, if at least ``adaptive_window`` epochs ran at the current
    epsilon and the mean success of the last ``adaptive_window`` of them is at least
    ``adaptive_target``, the next epoch gets max(em, eps * adaptive_factor).
    """
    config.validate()
    rates = np.asarray(successes, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(rates)) or np.any((rates < 0) | (rates > 1)):
        raise ValueError("training success rates must be finite and in [0, 1]")
    eps = np.empty(len(rates) + 1)
    eps[0] = current = float(config.e0)
    window, since_change = int(config.adaptive_window), 0
    for j in range(len(rates)):
        since_change += 1
        if since_change >= window and current > config.em and \
                rates[j - window + 1: j + 1].mean() >= config.adaptive_target:
            current = max(float(config.em), current * float(config.adaptive_factor))
            since_change = 0
        eps[j + 1] = current
    return eps


def epsilon_at(config: ScheduleConfig, epoch: int,
               successes: Sequence[float] | None = None) -> float:
    """Return epsilon for one epoch (``epoch >= 0``; ints and numpy ints, no floats or bools).

    ``successes`` (the training success rate of each earlier epoch) is needed by the
    adaptive kind only, and then for at least the ``epoch`` epochs before this one.

    Raises:
        ScheduleConfigError: ``config`` is invalid.
        ValueError: ``epoch`` is negative, or the adaptive kind lacks earlier successes.
        TypeError: ``epoch`` is not an integer.
    """
    if isinstance(epoch, bool):
        raise TypeError("epoch must be an int, got a bool")
    k = operator.index(epoch)
    if k < 0:
        raise ValueError(f"epoch must be >= 0, got {k}")
    if config.kind == "adaptive":
        have = 0 if successes is None else len(successes)
        if have < k:
            raise ValueError(f"the adaptive schedule needs the training success of the {k} "
                             f"epochs before epoch {k}, got {have}")
        return float(adaptive_epsilons(config, list(successes or [])[:k])[k])
    return float(epsilon_curve(config, np.array([k], dtype=np.int64))[0])

