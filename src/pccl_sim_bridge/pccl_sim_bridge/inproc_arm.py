"""The simulator behind the ``Arm`` interface, in this process (no DDS).

It does exactly what ``sim_node`` does per command (step the simulator, FK of the reported
joint angles), so the ros and inproc transports produce identical transitions.
"""

from __future__ import annotations

import itertools

import numpy as np

from pccl_msgs_py.arm import ArmState
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig
from pccl_sim_bridge.simulator import StepReport, UR5eSim


def arm_state(report: StepReport, kinematics: UR5eKinematics, stamp_ns: int) -> ArmState:
    """The contract's answer to a command: joint angles plus the FK pose of tool0."""
    pose = kinematics.fk(report.position)
    return ArmState(report.position, pose.position, pose.quat_xyzw, stamp_ns)


class InProcessArm:
    """``Arm`` over a UR5eSim in this process."""

    def __init__(self, config: SimConfig | None = None,
                 kinematics: UR5eKinematics | None = None) -> None:
        self.sim = UR5eSim(config)
        self.kinematics = kinematics or UR5eKinematics()
        self._stamps = itertools.count(1)
        self.last_report: StepReport | None = None

    def reset(self) -> ArmState:
        self.last_report = self.sim.reset()
        return arm_state(self.last_report, self.kinematics, next(self._stamps))

    def reseed(self, seed: int) -> None:
        """Restart the simulator's own randomness (sensor noise) from ``seed``."""
        self.sim.reset(seed=seed)

    def step(self, increment: np.ndarray) -> ArmState:
        self.last_report = self.sim.step(increment)
        return arm_state(self.last_report, self.kinematics, next(self._stamps))

    def true_tool_pose7(self) -> np.ndarray:
        """Where the tool really is (7,), position + quat xyzw, from the simulator's joint
        angles without sensor noise: what an evaluation judges success on."""
        pose = self.kinematics.fk(self.sim.joint_positions)
        return np.concatenate([pose.position, pose.quat_xyzw])

    def wait_until_ready(self, timeout_s: float) -> None:
        """An in-process simulator never goes silent."""

    def close(self) -> None:
        """Nothing to release in process."""
