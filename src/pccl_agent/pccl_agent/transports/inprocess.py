"""The simulator in this process behind the ``Arm`` interface (no DDS): the one module of the
agent that names the simulator.

Everything that needs MuJoCo is imported when first used, so over ROS the agent process never
loads it. ``SimConfig`` itself needs no MuJoCo.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig

if TYPE_CHECKING:
    from pccl_sim_bridge.arm_batch import InProcessArmBatch
    from pccl_sim_bridge.inproc_arm import InProcessArm


def inprocess_sim_config(mode: str, seed: int, position_noise_std: float = 0.0,
                         actuation_delay_s: float = 0.0) -> SimConfig:
    """The simulator for an arm mode and seed; an actuation delay lengthens the control
    period by as much, so the delay never cuts a move short."""
    config = SimConfig(mode=mode, position_noise_std=position_noise_std,
                       actuation_delay_s=actuation_delay_s, seed=seed)
    config.control_period += actuation_delay_s
    return config


def make_inprocess_arm(config: SimConfig,
                       kinematics: UR5eKinematics | None = None) -> InProcessArm:
    """An ``Arm`` over the MuJoCo UR5e in this process."""
    from pccl_sim_bridge.inproc_arm import InProcessArm

    return InProcessArm(config, kinematics)


def make_inprocess_arm_batch(config: SimConfig, n: int,
                             kinematics: UR5eKinematics | None = None) -> InProcessArmBatch:
    """``n`` arms of ``config`` stepped together (kinematic: numpy only; dynamic: MuJoCo)."""
    from pccl_sim_bridge.arm_batch import InProcessArmBatch

    return InProcessArmBatch(config, n, kinematics)


def render_arm(joint_sets: np.ndarray, goal7: np.ndarray, width: int, height: int
               ) -> list[np.ndarray]:
    """Offscreen pictures of the simulated arm at each joint vector of ``joint_sets`` (N, 6),
    the goal pose marked (see ``pccl_sim_bridge.render``)."""
    from pccl_sim_bridge.render import render_arm as render

    return render(joint_sets, goal7, width, height)
