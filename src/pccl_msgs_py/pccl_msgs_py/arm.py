"""The ``Arm`` interface the trainer drives: one implementation calls the simulator in
process, one goes over the ROS topics of the contract. Pure Python, no ROS import."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class ArmState:
    """What the arm reports after a reset or a step."""

    joint_positions: np.ndarray  # (6,) rad, JOINT_NAMES order
    ee_position: np.ndarray  # (3,) m, tool0 in base_link
    ee_quat_xyzw: np.ndarray  # (4,) unit quaternion, tool0 in base_link
    stamp_ns: int  # identifies the step this state answers


class ArmTimeoutError(RuntimeError):
    """The arm did not answer in time; the message names the silent topic or service."""


class Arm(Protocol):
    """A UR5e that moves by joint increments in lockstep."""

    def reset(self) -> ArmState:
        """Move to the initial pose; return once the arm is there."""
        ...

    def step(self, increment: np.ndarray) -> ArmState:
        """Apply a joint increment (6,) rad; return the state that answers it."""
        ...

    def wait_until_ready(self, timeout_s: float) -> None:
        """Block until the arm answers again (after it went silent), or raise
        ArmTimeoutError after ``timeout_s``."""
        ...

    def close(self) -> None:
        """Release what the arm holds (processes, ROS entities)."""
        ...
