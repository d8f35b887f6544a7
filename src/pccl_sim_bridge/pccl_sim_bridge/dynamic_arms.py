"""N dynamic UR5e arms of one MuJoCo model, stepped together by ``mujoco.rollout``.

``UR5eSim.step`` runs one arm's control period as a Python loop of settle checks, each a
few substeps in C: for N arms that loop runs N times, and on small increments (a policy's
last steps before a goal settle in a few checks) its Python (the servo schedule, the settle
test, a MuJoCo call) costs about as much as the physics. Here every arm's physics
state is a row of one array, and each settle check is one ``rollout`` call for all arms
still moving, with the schedule and the settle test computed for all of them in numpy.

The physics is ``UR5eSim``'s, step for step: the same model (``build_model``), the same
clamp, cubic schedule (``cubic_servo_command``), dead time and settle test, so a row ends
each step in the state a ``UR5eSim`` given the same increments ends in, bit for bit
(tests/unit/test_dynamic_arms.py, which also drives an elbow past its limit). ``rollout``
does not carry the constraint solver's warm start from one call to the next as
``mj_step`` does from substep to substep; in this contact-free model the only constraints
are the joint limits, and with one of them active the solver lands on the same bits from
either start (the test above).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from mujoco import rollout

from pccl_sim_bridge.clamping import clamp_setpoint
from pccl_sim_bridge.sim_config import SimConfig, cubic_servo_command, move_durations
from pccl_sim_bridge.simulator import build_model

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL


class DynamicArms:
    """``n`` dynamic arms of one ``SimConfig`` (its mode is ignored: these are dynamic)."""

    def __init__(self, config: SimConfig, n: int) -> None:
        if n < 1:
            raise ValueError(f"dynamic arms need n >= 1, got {n}")
        config.validate()
        self.config = config
        self.n = int(n)
        self.model = build_model(config)
        self._data = mujoco.MjData(self.model)  # rollout's scratch, one thread
        self._rollout = rollout.Rollout(nthread=0)  # on the calling thread: cores are shared
        self._velocity_gain = (-self.model.actuator_biasprm[:, 2]
                               / self.model.actuator_gainprm[:, 0])
        nstate = mujoco.mj_stateSize(self.model, _STATE)
        # FULLPHYSICS is [time, qpos, qvel, act, ...]: the joints' slices in a state row.
        nq, nv = self.model.nq, self.model.nv
        self._qpos = slice(1, 1 + nq)
        self._qvel = slice(1 + nq, 1 + nq + nv)
        self._states = np.zeros((self.n, nstate))
        self._ctrl = np.zeros((self.n, self.model.nu))  # what each arm's servos hold
        self._setpoints = np.zeros((self.n, self.model.nu))
        self.substeps_run = 0
        """Physics substeps run so far, summed over arms (what the physics cost)."""
        self._initial_state = self._rest_state(np.asarray(config.initial_pose, dtype=float))
        self.reset(np.arange(self.n))

    def _rest_state(self, pose: np.ndarray) -> np.ndarray:
        """The state ``UR5eSim.reset`` leaves: at rest at ``pose``, forward-computed."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = pose
        data.ctrl[:] = pose
        mujoco.mj_forward(self.model, data)
        state = np.zeros(self._states.shape[1])
        mujoco.mj_getState(self.model, data, state, _STATE)
        return state

    @property
    def joint_positions(self) -> np.ndarray:
        """True joint angles (n, 6) rad, without sensor noise (a copy)."""
        return self._states[:, self._qpos].copy()

    def reset(self, indices: np.ndarray) -> None:
        """Put the arms ``indices`` at rest at the initial pose."""
        self._states[indices] = self._initial_state
        self._ctrl[indices] = self._initial_state[self._qpos]
        self._setpoints[indices] = self._initial_state[self._qpos]

    def step(self, indices: np.ndarray, increments: np.ndarray) -> None:
        """Apply one increment (k, 6) rad to each arm of ``indices`` (k,), distinct and
        already validated (finite, the right shape): the caller's contract checks."""
        cfg = self.config
        indices = np.asarray(indices, dtype=np.int64)
        goal, _, _ = clamp_setpoint(self._setpoints[indices], increments, cfg.max_step,
                                    cfg.limits)
        # Moves start from where the joints are, not from the last setpoint (UR5eSim.step).
        start = self._states[indices][:, self._qpos]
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
            self._advance(rows, chunk)
            arrived = durations[moving] <= t
            if arrived.any():
                settled = arrived & self._settled(rows, goal[moving])
                moving = moving[~settled]
                if moving.size == 0:
                    return

    def _advance(self, rows: np.ndarray, nstep: int) -> None:
        """``nstep`` substeps of the arms ``rows`` under their held commands, in one call."""
        initial = np.ascontiguousarray(self._states[rows])
        control = np.ascontiguousarray(np.repeat(self._ctrl[rows][:, None, :], nstep, axis=1))
        out = np.empty((len(rows), nstep, initial.shape[1]))
        self._rollout.rollout([self.model] * len(rows), [self._data], initial, control,
                              control_spec=_CONTROL.value, skip_checks=True, nstep=nstep,
                              state=out)
        self._states[rows] = out[:, -1]
        self.substeps_run += len(rows) * nstep

    def _settled(self, rows: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``UR5eSim._settled`` for each arm of ``rows``: (k,) bool."""
        states, cfg = self._states[rows], self.config
        near = np.max(np.abs(states[:, self._qpos] - goal), axis=1) <= cfg.settle_position_tol
        still = np.max(np.abs(states[:, self._qvel]), axis=1) <= cfg.settle_velocity_tol
        return near & still

    def close(self) -> None:
        """Stop the rollout object (it holds no threads here; idempotent)."""
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None
