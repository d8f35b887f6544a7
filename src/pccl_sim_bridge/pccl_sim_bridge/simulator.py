"""A ROS-free MuJoCo UR5e that applies joint increments, in two modes.

``dynamic``: position servos with gravity compensation (as UR's own controller does); the
increment becomes a new setpoint that is ramped at no more than the joint velocity limit,
and physics runs until the joints settle or the control period ends. ``kinematic``: ideal
tracking (the joints jump to the setpoint), for fast experiments. Both clamp every
increment to the per-step maximum and every setpoint to the joint limits (never wrapped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_EFFORT,
    NUM_JOINTS,
    validate_joint_vector,
)
from pccl_sim_bridge.clamping import clamp_setpoint
from pccl_sim_bridge.description import ur5e_urdf_path
from pccl_sim_bridge.sim_config import SimConfig, cubic_servo_command, move_duration


@dataclass
class StepReport:
    """What one step did: the state after it and how the command was limited."""

    position: np.ndarray  # (6,) rad, as reported (with sensor noise if configured)
    velocity: np.ndarray  # (6,) rad/s
    effort: np.ndarray  # (6,) Nm, actuator forces
    setpoint: np.ndarray  # (6,) rad, the target after clamping
    step_clamped: bool  # some |increment| exceeded max_step and was cut to it
    limit_clamped: bool  # some setpoint would have crossed a joint limit
    settled: bool  # dynamic: joints reached the setpoint within tolerance in time
    sim_time: float  # simulated seconds this step took


class UR5eSim:
    """The simulated UR5e. Seeded, deterministic, and single-threaded by design."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.config.validate()
        self.model = build_model(self.config)
        self.data = mujoco.MjData(self.model)
        self._rng = np.random.default_rng(self.config.seed)
        # kv / kp per joint, read back from the compiled servos.
        model = self.model
        self._velocity_gain = -model.actuator_biasprm[:, 2] / model.actuator_gainprm[:, 0]
        self.setpoint = np.zeros(NUM_JOINTS)
        self.reset()

    # -- state -------------------------------------------------------------------------
    def reset(self, pose: np.ndarray | None = None, seed: int | None = None) -> StepReport:
        """Put the arm at rest at ``pose`` (default: the configured initial pose)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        q0 = np.asarray(self.config.initial_pose if pose is None else pose, dtype=np.float64)
        q0 = validate_joint_vector(q0, "reset pose")
        if np.any(q0 < self.config.limits[:, 0]) or np.any(q0 > self.config.limits[:, 1]):
            raise ValueError(f"reset pose {q0.tolist()} is outside the joint limits")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q0
        self.data.ctrl[:] = q0
        mujoco.mj_forward(self.model, self.data)
        self.setpoint = q0.copy()
        return self._report(False, False, True, 0.0)

    @property
    def joint_positions(self) -> np.ndarray:
        """True joint angles (6,) rad, without sensor noise."""
        return self.data.qpos[:NUM_JOINTS].copy()

    # -- stepping ----------------------------------------------------------------------
    def step(self, increment: np.ndarray) -> StepReport:
        """Apply one joint increment (6,) rad; raises ContractError on NaN/inf/wrong size."""
        increment = validate_joint_vector(increment, "joint increment")
        setpoint, step_clamped, limit_clamped = clamp_setpoint(
            self.setpoint, increment, self.config.max_step, self.config.limits)
        # Dynamic moves start from where the joints are, not from the last setpoint: a step
        # cut short by the control period must not be followed by a jump in the reference.
        start = self.data.qpos[:NUM_JOINTS].copy()
        self.setpoint = setpoint
        if self.config.mode == "kinematic":
            self.data.qpos[:] = setpoint
            self.data.qvel[:] = 0.0
            self.data.ctrl[:] = setpoint
            return self._report(step_clamped, limit_clamped, True, 0.0)
        settled, sim_time = self._track(start, setpoint)
        return self._report(step_clamped, limit_clamped, settled, sim_time)

    def _track(self, start: np.ndarray, goal: np.ndarray) -> tuple[bool, float]:
        """Move the servo setpoint from ``start`` to ``goal`` along a cubic (zero velocity at
        both ends) timed so no joint exceeds its velocity or acceleration limit, then hold
        it until the joints settle or the control period runs out."""
        cfg = self.config
        m, d = self.model, self.data
        chunk = cfg.substeps_per_check
        chunk_dt = chunk * cfg.timestep
        n_chunks = max(1, math.ceil(cfg.control_period / chunk_dt - 1e-9))
        delta = goal - start
        duration = move_duration(delta, cfg.max_acceleration)
        delay = cfg.actuation_delay_s
        for k in range(1, n_chunks + 1):
            t = k * chunk_dt - delay  # time since the motion started
            if t <= 0:
                pass  # dead time: the servos still hold the previous command
            elif t < duration:
                d.ctrl[:] = cubic_servo_command(start, delta, duration, t,
                                                self._velocity_gain)
            else:
                d.ctrl[:] = goal
            mujoco.mj_step(m, d, nstep=chunk)
            if t >= duration and self._settled(goal):
                return True, k * chunk_dt
        return False, n_chunks * chunk_dt

    def _settled(self, goal: np.ndarray) -> bool:
        d = self.data
        return bool(np.max(np.abs(d.qpos - goal)) <= self.config.settle_position_tol
                    and np.max(np.abs(d.qvel)) <= self.config.settle_velocity_tol)

    def _report(self, step_clamped: bool, limit_clamped: bool, settled: bool,
                sim_time: float) -> StepReport:
        position = self.data.qpos[:NUM_JOINTS].copy()
        if self.config.position_noise_std > 0:
            position += self._rng.normal(0.0, self.config.position_noise_std, NUM_JOINTS)
        return StepReport(
            position=position,
            velocity=self.data.qvel[:NUM_JOINTS].copy(),
            effort=self.data.actuator_force[:NUM_JOINTS].copy(),
            setpoint=self.setpoint.copy(),
            step_clamped=step_clamped,
            limit_clamped=limit_clamped,
            settled=settled,
            sim_time=sim_time,
        )


def build_model(config: SimConfig) -> mujoco.MjModel:
    """Compile the URDF into a MuJoCo model with servos, gravity compensation, a table."""
    path = Path(config.urdf_path) if config.urdf_path else ur5e_urdf_path()
    spec = mujoco.MjSpec.from_file(str(path))
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # reach task: no contacts
    for body in spec.bodies:
        body.gravcomp = 1.0  # the UR controller compensates gravity; servos only track
    joints = {j.name: j for j in spec.joints}
    if tuple(joints) != JOINT_NAMES:
        raise ValueError(f"description joints {list(joints)} are not the UR joints")
    for name in JOINT_NAMES:
        joints[name].armature = config.armature
    table = spec.worldbody.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_PLANE
    table.size = [1.5, 1.5, 0.01]
    table.rgba = [0.55, 0.45, 0.35, 1.0]
    # Actuators come after a first compile, so the damping uses the real joint inertia.
    inertia = _joint_inertia(spec.compile(), config.initial_pose)
    for i, name in enumerate(JOINT_NAMES):
        kp = config.servo_kp[i]
        kv = 2.0 * config.servo_damping_ratio * math.sqrt(kp * inertia[i])
        act = spec.add_actuator()
        act.name = name.removesuffix("_joint")
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.target = name
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm[0] = kp
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[0:3] = [0.0, -kp, -kv]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-MAX_EFFORT[i], MAX_EFFORT[i]]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = config.limits[i].tolist()
    return spec.compile()


def _joint_inertia(model: mujoco.MjModel, pose: tuple[float, ...]) -> np.ndarray:
    """Diagonal of the joint-space inertia matrix (6,) at ``pose``, armature included."""
    data = mujoco.MjData(model)
    data.qpos[:] = pose
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)  # MuJoCo 4 signature (m, d, dst)
    return np.diag(full)[:NUM_JOINTS].copy()
