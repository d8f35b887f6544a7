"""N dynamic UR5e arms of one MuJoCo model, stepped together by ``mujoco.batch``.

``UR5eSim.step`` runs one arm's control period as a Python loop of settle checks, each a
few substeps in C: for N arms that loop runs N times, and on small increments (a policy's
last steps before a goal settle in a few checks) its Python (the servo schedule, the settle
test, a MuJoCo call) costs about as much as the physics. Here every arm is a simulation of
one ``mujoco.batch.Batch``, and each settle check is one ``Batch.step`` call for all arms
still moving, with the schedule and the settle test computed for all of them in numpy.

The physics is ``UR5eSim``'s, step for step: the same model (``build_model``), the same
clamp, cubic schedule (``cubic_servo_command``), dead time and settle test, and a batch's
state rows carry everything ``mj_step`` carries from one call to the next (the constraint
solver's warm start and the held controls included), so a row ends each step in the state
a ``UR5eSim`` given the same increments ends in, bit for bit
(tests/unit/test_dynamic_arms.py, joint limits included).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from pccl_sim_bridge.clamping import clamp_setpoint
from pccl_sim_bridge.sim_config import SimConfig, cubic_servo_command, move_durations
from pccl_sim_bridge.simulator import build_model


class DynamicArms:
    """``n`` dynamic arms of one ``SimConfig`` (its mode is ignored: these are dynamic)."""

    def __init__(self, config: SimConfig, n: int) -> None:
        if n < 1:
            raise ValueError(f"dynamic arms need n >= 1, got {n}")
        config.validate()
        self.config = config
        self.n = int(n)
        self.model = build_model(config)
        # One thread, the caller's: the cores are the runs' (experiments --jobs).
        self._batch = mj_batch.Batch(self.model, nsim=self.n, nthread=1)
        self._qpos = self._batch.bind("qpos")  # live views of the state rows (n, 6)
        self._qvel = self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")  # what each arm's servos hold
        self._velocity_gain = (-self.model.actuator_biasprm[:, 2]
                               / self.model.actuator_gainprm[:, 0])
        self._initial = np.asarray(config.initial_pose, dtype=np.float64)
        self._setpoints = np.tile(self._initial, (self.n, 1))
        self.substeps_run = 0
        """Physics substeps run so far, summed over arms (what the physics cost)."""
        self.reset(np.arange(self.n))

    @property
    def joint_positions(self) -> np.ndarray:
        """True joint angles (n, 6) rad, without sensor noise (a copy)."""
        return self._qpos.copy()

    @property
    def joint_velocities(self) -> np.ndarray:
        """Joint velocities (n, 6) rad/s (a copy)."""
        return self._qvel.copy()

    def reset(self, indices: np.ndarray) -> None:
        """Put the arms ``indices`` at rest at the initial pose, as ``UR5eSim.reset``."""
        ids = np.unique(np.asarray(indices, dtype=np.int64))
        if ids.size == 0:
            return
        self._batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = self._initial
        self._ctrl[ids] = self._initial
        self._batch.forward(ids)
        self._setpoints[ids] = self._initial

    def step(self, indices: np.ndarray, increments: np.ndarray) -> None:
        """Apply one increment (k, 6) rad to each arm of ``indices`` (k distinct ids, any
        order), already validated (finite, the right shape): the caller checks the
        contract."""
        cfg = self.config
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size == 0:
            return
        order = np.argsort(indices)  # the batch steps sorted ids; arms are independent
        indices, increments = indices[order], np.asarray(increments)[order]
        if np.any(indices[1:] == indices[:-1]):
            raise ValueError(f"arm indices must be distinct, got {indices.tolist()}")
        goal, _, _ = clamp_setpoint(self._setpoints[indices], increments, cfg.max_step,
                                    cfg.limits)
        # Moves start from where the joints are, not from the last setpoint (UR5eSim.step).
        start = self._qpos[indices].copy()
        delta = goal - start
        durations = move_durations(delta, cfg.max_acceleration)
        self._setpoints[indices] = goal
        chunk = cfg.substeps_per_check
        chunk_dt = chunk * cfg.timestep
        n_chunks = max(1, math.ceil(cfg.control_period / chunk_dt - 1e-9))
        moving = np.arange(len(indices))  # rows of this call still stepping
        for k in range(1, n_chunks + 1):
            t = k * chunk_dt - cfg.actuation_delay_s  # time since the motion started
            rows = indices[moving]
            if t > 0:  # before that: dead time, the servos hold the previous command
                ramping = durations[moving] > t
                ctrl = np.where(ramping[:, None], 0.0, goal[moving])
                if ramping.any():
                    ramp = moving[ramping]
                    ctrl[ramping] = cubic_servo_command(start[ramp], delta[ramp],
                                                        durations[ramp].tolist(), t,
                                                        self._velocity_gain)
                self._ctrl[rows] = ctrl
            self._batch.step(rows, nstep=chunk)
            self.substeps_run += len(rows) * chunk
            arrived = durations[moving] <= t
            if arrived.any():
                settled = arrived & self._settled(rows, goal[moving])
                moving = moving[~settled]
                if moving.size == 0:
                    return

    def _settled(self, rows: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``UR5eSim._settled`` for each arm of ``rows``: (k,) bool."""
        cfg = self.config
        near = np.max(np.abs(self._qpos[rows] - goal), axis=1) <= cfg.settle_position_tol
        still = np.max(np.abs(self._qvel[rows]), axis=1) <= cfg.settle_velocity_tol
        return near & still
