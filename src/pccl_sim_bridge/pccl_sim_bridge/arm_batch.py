"""N simulated UR5e arms stepped together in this process, for vectorized training.

One call steps every arm named by ``indices``: the kinematic mode clamps and applies all
increments as (k, 6) numpy arrays (no MuJoCo at all: ideal tracking is arithmetic), the
dynamic mode steps all of them through one MuJoCo model with ``DynamicArms`` (one
``mujoco.batch`` step per settle check, the same physics as ``UR5eSim`` bit for bit). FK
is Pinocchio's, batched, as everywhere else. Each arm has its own sensor-noise stream, so a
seeded batch is deterministic for a given N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pccl_msgs_py.contract import NUM_JOINTS, ContractError
from pccl_sim_bridge.clamping import clamp_setpoint
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig


@dataclass
class BatchState:
    """What k arms report after a reset or a step, row i for ``indices[i]``."""

    joint_positions: np.ndarray  # (k, 6) rad, as reported (with sensor noise if configured)
    pose7: np.ndarray  # (k, 7) FK of the reported joints: position + quat xyzw


class InProcessArmBatch:
    """``n`` arms of one ``SimConfig`` (the i-th with noise seed child i of ``config.seed``)."""

    def __init__(self, config: SimConfig, n: int,
                 kinematics: UR5eKinematics | None = None) -> None:
        if n < 1:
            raise ValueError(f"an arm batch needs n >= 1 arms, got {n}")
        config.validate()
        self.config = config
        self.n = int(n)
        self.kinematics = kinematics or UR5eKinematics()
        seeds = [int(s.generate_state(1)[0])
                 for s in np.random.SeedSequence(config.seed).spawn(self.n)]
        self._initial = np.asarray(config.initial_pose, dtype=np.float64)
        self._limits = np.asarray(config.limits, dtype=np.float64)
        self._dynamic = None
        if config.mode == "dynamic":
            from pccl_sim_bridge.dynamic_arms import DynamicArms  # MuJoCo only for dynamics

            self._dynamic = DynamicArms(config, self.n)
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._joints = np.tile(self._initial, (self.n, 1))  # true joint angles (n, 6)
        self._setpoints = self._joints.copy()  # kinematic mode: where each arm was sent

    def _check(self, indices: np.ndarray, increments: np.ndarray | None = None) -> None:
        if indices.ndim != 1 or (indices.size and (indices.min() < 0 or indices.max() >= self.n)):
            raise ValueError(f"arm indices must lie in [0, {self.n}), got {indices.tolist()}")
        if len(set(indices.tolist())) != indices.size:  # a set: cheaper than np.unique here
            raise ValueError(f"arm indices must be distinct, got {indices.tolist()}")
        if increments is not None:
            if increments.shape != (len(indices), NUM_JOINTS):
                raise ContractError(f"joint increments must be ({len(indices)}, {NUM_JOINTS}),"
                                    f" got {increments.shape}")
            if not np.all(np.isfinite(increments)):
                raise ContractError("joint increments must be finite (NaN or inf refused)")

    def _report(self, indices: np.ndarray) -> BatchState:
        joints = self._joints[indices].copy()
        std = self.config.position_noise_std
        if std > 0:
            joints += np.stack([self._rngs[i].normal(0.0, std, NUM_JOINTS) for i in indices])
        positions, quats = self.kinematics.fk_batch(joints)
        return BatchState(joints, np.concatenate([positions, quats], axis=1))

    def reset(self, indices: np.ndarray) -> BatchState:
        """Put the arms ``indices`` at rest at the initial pose."""
        indices = np.asarray(indices, dtype=np.int64)
        self._check(indices)
        if self._dynamic is not None:
            self._dynamic.reset(indices)
        self._joints[indices] = self._initial
        self._setpoints[indices] = self._initial
        return self._report(indices)

    def step(self, indices: np.ndarray, increments: np.ndarray) -> BatchState:
        """Apply one increment (k, 6) rad per arm of ``indices`` (k,); every arm answers."""
        indices = np.asarray(indices, dtype=np.int64)
        increments = np.asarray(increments, dtype=np.float64)
        self._check(indices, increments)
        if self._dynamic is None:
            new, _, _ = clamp_setpoint(self._setpoints[indices], increments,
                                       self.config.max_step, self._limits)
            self._setpoints[indices] = new
            self._joints[indices] = new
        else:
            self._dynamic.step(indices, increments)
            self._joints[indices] = self._dynamic.joint_positions[indices]
        return self._report(indices)

    def true_tool_pose7(self, indices: np.ndarray) -> np.ndarray:
        """Where the tools really are (k, 7), from the true joint angles (no sensor noise)."""
        positions, quats = self.kinematics.fk_batch(self._joints[np.asarray(indices)])
        return np.concatenate([positions, quats], axis=1)

    def close(self) -> None:
        """Nothing to release in process."""
