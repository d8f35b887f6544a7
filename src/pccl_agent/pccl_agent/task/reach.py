"""The paper's reach task, ROS-free: observations, distances, success, rewards, actions.

A pose is kept as position (3,) + quaternion xyzw (4,) ("pose7") for exact distances; the
network sees state and goal in the chosen orientation encoding ("rpy" as the paper, or a
continuous "quat"). The UVFA input is concat(state, goal, epsilon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pccl_agent.task.rotations import (
    canonical_quat,
    geodesic_angle,
    quat_to_matrix,
    quat_to_rpy,
    rpy_to_quat,
    wrap_angle,
)
from pccl_agent.task.wrist import WRIST_COUPLING_RULES, coupled_wrist_1
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import MAX_STEP_RAD, NUM_JOINTS, POSITION_LIMITS
from pccl_sim_bridge.analytic_ik import BranchCache
from pccl_sim_bridge.jacobian import damped_least_squares, tool_jacobian

REWARDS = ("dense", "sparse")
ORIENTATION_DISTANCES = ("geodesic", "euler")
ENCODINGS = ("rpy", "quat")
STEP_SCALINGS = ("fixed", "goal_distance")
GOAL_ERROR_UNITS = ("epsilon", "direction")
DENSE_SHAPES = ("linear", "log")
_LIMITS = POSITION_LIMITS.tolist()


@dataclass
class TaskConfig:
    """The reach task as the paper defines it (defaults), with its open choices as fields."""

    reward: str = "dense"
    """'dense': 1 on success else -(w_p d_pos + w_o d_orient); 'sparse': 1 or sparse_penalty."""
    dense_shape: str = "linear"
    """Shape of the dense penalty. 'linear' (the paper): -(w_p d_pos + w_o d_orient).
    'log': -(w_p ln(1 + d_pos / eps) + w_o ln(1 + d_orient / eps)), scale-free like the
    'direction' features: going from 3 to 2 cm at eps = 2 cm is worth 0.11 instead of 0.005,
    so the critic's action gradient near the goal is not lost in its approximation error.
    A function of (achieved, desired, eps) only, so replay relabelling recomputes it."""
    position_weight: float = 0.5
    """Weight of the position distance in the dense reward (the paper's alpha)."""
    orientation_weight: float = 0.5
    """Weight of the orientation distance in the dense reward (the paper's beta)."""
    sparse_penalty: float = -0.02
    """Sparse reward of a step that does not succeed (the paper's energy cost)."""
    orientation_distance: str = "geodesic"
    """'geodesic': rotation angle between the poses (rad); 'euler': norm of the wrapped
    roll-pitch-yaw difference, paper style."""
    encoding: str = "rpy"
    """Orientation in state and goal: 'rpy' (the paper) or 'quat' (continuous, qw >= 0)."""
    max_steps: int = 100
    """Steps per episode; an episode also ends at the first success."""
    wrist_coupling: bool = True
    """wrist_1 follows shoulder_lift and elbow (the paper's action equation)."""
    wrist_coupling_rule: str = "paper"
    """Which coupling (goal_sampler.WRIST_COUPLING_RULES): 'paper', the paper's equation
    with its jump between two branches, or 'planar', wrist_1 = -shoulder_lift - elbow
    everywhere (the tool roll fixed, no jump). goals.wrist_coupling_rule must match."""
    action_scale: float = MAX_STEP_RAD
    """Joint change (rad) of an action of 1; the paper's pi/6."""
    goal_error_features: bool = False
    """Also give the networks the goal error in units of epsilon: (goal - tool) position
    and the rotation vector from tool to goal orientation, each divided by epsilon and
    clipped to +-goal_error_clip. Success is exactly 'both norms <= 1' in these units, which
    raw poses in metres (a 1 cm error is a 0.01 input change) hide from the networks."""
    goal_error_clip: float = 20.0
    """Clip of the goal-error features (only with goal_error_features)."""
    goal_error_units: str = "epsilon"
    """Units of the goal-error features: 'epsilon' (6 values, the error / epsilon, clipped)
    or 'direction' (7 values: the unit 6-D error direction and ln(|error| / epsilon),
    clipped): scale-free, so the same inputs mean the same thing at 20 cm and at 2 mm,
    which is what goal_distance step scaling needs to be learnable at every precision."""
    step_scaling: str = "fixed"
    """'fixed' (the paper): an action of 1 is action_scale rad at any distance.
    'goal_distance': a fine-motion phase near the goal: the step of an action of 1 is
    step_gain * (d_pos + d_orient) rad, within [min_step, action_scale], so a policy that
    points the right way shrinks the error geometrically and exploration noise near the
    goal is as small as the error. Needs the goal, so it cannot be combined with HER goal
    relabelling (a stored action would mean a different step under another goal)."""
    step_gain: float = 1.5
    """Rad of step per metre-plus-radian of goal error (only with goal_distance)."""
    min_step: float = 1e-3
    """Smallest step (rad) of an action of 1 (only with goal_distance)."""
    jacobian_step_features: bool = False
    """Also give the networks the damped-least-squares joint step towards the goal, in
    action units (the action that would make that step, clipped to [-1, 1]): 6 values from
    the arm's own Jacobian (``pccl_sim_bridge.jacobian``) at the state's joints. With all six
    joints free the policy otherwise has to learn the inverse Jacobian of the whole
    workspace from reward alone; with it, it learns when to follow the local step and when
    not (joint limits, the wrong IK branch). Recomputed from (state, goal), so relabelled
    goals get their own."""
    jacobian_damping: float = 0.05
    """Damping of that least-squares step (only with jacobian_step_features)."""
    ik_step_features: bool = False
    """Also give the networks the joint step to the goal's closed-form IK solution nearest
    the arm (``pccl_sim_bridge.analytic_ik``, inside the joint limits, each joint the
    shortest turn), in action units clipped to [-1, 1]: 6 values. The damped step above is
    local and stalls in the pose error's local minima (the elbow straightened, another
    branch needed: a fifth of the any-pose goals); this one points along a whole route in
    joint space, so the policy learns the closed-loop motion (speed near the goal, the
    dynamic arm's lag and noise) rather than the inverse kinematics. Needs all six joints
    free (task.wrist_coupling false)."""
    aim_fraction: float = 1.0
    """Deployment (evaluation and serving; training ignores it): a reach for a precision
    epsilon asks the policy for aim_fraction * epsilon (its epsilon input and the stop test
    on the arm's readings) and is judged at epsilon. Noisy joint readings make the first
    reading inside epsilon a poor witness of the true pose (the stand-in's 0.002 rad per
    joint is ~0.005 rad at the tool, half of 0.01): aiming inside the tolerance leaves that
    noise a margin. 1 = the paper's rule, stop at the first reading within epsilon."""

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got '{self.reward}'")
        if self.dense_shape not in DENSE_SHAPES:
            raise ValueError(f"dense_shape must be one of {DENSE_SHAPES}, "
                             f"got '{self.dense_shape}'")
        if self.orientation_distance not in ORIENTATION_DISTANCES:
            raise ValueError(f"orientation_distance must be one of {ORIENTATION_DISTANCES}, "
                             f"got '{self.orientation_distance}'")
        if self.encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {ENCODINGS}, got '{self.encoding}'")
        if self.position_weight < 0 or self.orientation_weight < 0:
            raise ValueError("position_weight and orientation_weight must be >= 0")
        if not math.isclose(self.position_weight + self.orientation_weight, 1.0):
            raise ValueError("position_weight + orientation_weight must be 1 (the paper's rule)")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not (0 < self.action_scale <= MAX_STEP_RAD + 1e-12):
            raise ValueError(f"action_scale must be in (0, pi/6], got {self.action_scale}")
        if not (math.isfinite(self.goal_error_clip) and self.goal_error_clip > 0):
            raise ValueError(f"goal_error_clip must be > 0, got {self.goal_error_clip}")
        if self.goal_error_units not in GOAL_ERROR_UNITS:
            raise ValueError(f"goal_error_units must be one of {GOAL_ERROR_UNITS}, "
                             f"got '{self.goal_error_units}'")
        if self.wrist_coupling_rule not in WRIST_COUPLING_RULES:
            raise ValueError(f"wrist_coupling_rule must be one of {WRIST_COUPLING_RULES}, "
                             f"got '{self.wrist_coupling_rule}'")
        if self.step_scaling not in STEP_SCALINGS:
            raise ValueError(f"step_scaling must be one of {STEP_SCALINGS}, "
                             f"got '{self.step_scaling}'")
        if not (math.isfinite(self.step_gain) and self.step_gain > 0):
            raise ValueError(f"step_gain must be > 0, got {self.step_gain}")
        if not (0 < self.min_step <= self.action_scale):
            raise ValueError(f"min_step must be in (0, action_scale], got {self.min_step}")
        if not (math.isfinite(self.jacobian_damping) and self.jacobian_damping > 0):
            raise ValueError(f"jacobian_damping must be > 0, got {self.jacobian_damping}")
        if not 0.0 < self.aim_fraction <= 1.0:  # also refuses NaN
            raise ValueError(f"aim_fraction must be in (0, 1], got {self.aim_fraction}")
        if self.ik_step_features and self.wrist_coupling:
            raise ValueError("ik_step_features needs wrist_coupling false: a coupled wrist_1 "
                             "cannot follow an IK solution's own wrist_1")


class ReachTask:
    """Turns arm states and goals into network inputs, rewards and increments."""

    def __init__(self, config: TaskConfig | None = None) -> None:
        self.config = config or TaskConfig()
        self.config.validate()
        self.orient_dim = 3 if self.config.encoding == "rpy" else 4
        self.goal_dim = 3 + self.orient_dim
        self.state_dim = self.goal_dim + NUM_JOINTS
        self.obs_dim = self.state_dim + self.goal_dim + 1  # UVFA: + epsilon
        if self.config.goal_error_features:
            self.obs_dim += 6 if self.config.goal_error_units == "epsilon" else 7
        if self.config.jacobian_step_features:
            self.obs_dim += NUM_JOINTS
        if self.config.ik_step_features:
            self.obs_dim += NUM_JOINTS
        self._ik_branches = BranchCache()  # each goal solved once (ik_step)
        self.act_dim = NUM_JOINTS

    def aim(self, epsilon: float) -> float:
        """The precision a reach for ``epsilon`` asks of the policy and stops at
        (``TaskConfig.aim_fraction``); the reach is still judged at ``epsilon``."""
        return float(epsilon) * self.config.aim_fraction

    # -- encodings ---------------------------------------------------------------------
    def encode_pose(self, pose7: np.ndarray) -> np.ndarray:
        """Goal-space vectors (..., goal_dim) of poses (..., 7) = position + quat xyzw."""
        pose7 = np.asarray(pose7, dtype=np.float64)
        quat = canonical_quat(pose7[..., 3:7])
        orient = quat_to_rpy(quat) if self.config.encoding == "rpy" else quat
        return np.concatenate([pose7[..., :3], orient], axis=-1)

    def decode_pose(self, goal_vec: np.ndarray) -> np.ndarray:
        """Poses (..., 7) of goal-space vectors (..., goal_dim)."""
        goal_vec = np.asarray(goal_vec, dtype=np.float64)
        orient = goal_vec[..., 3:]
        if self.config.encoding == "rpy":
            quat = rpy_to_quat(orient)
        else:
            quat = orient / np.linalg.norm(orient, axis=-1, keepdims=True)
        return np.concatenate([goal_vec[..., :3], quat], axis=-1)

    @staticmethod
    def pose7(state: ArmState) -> np.ndarray:
        """The achieved pose (7,) of an arm state."""
        return np.concatenate([state.ee_position, state.ee_quat_xyzw])

    def state_vector(self, state: ArmState) -> np.ndarray:
        """The paper's state (state_dim,): tool pose then the six joint angles."""
        return np.concatenate([self.encode_pose(self.pose7(state)), state.joint_positions])

    def observation(self, state_vec: np.ndarray, goal_vec: np.ndarray,
                    epsilon: float | np.ndarray) -> np.ndarray:
        """The UVFA input (..., obs_dim) = concat(state, goal, epsilon[, goal error / eps])."""
        if np.ndim(state_vec) == 1 and np.ndim(goal_vec) == 1 and np.ndim(epsilon) == 0:
            eps_one = np.array([float(epsilon)])  # the per-step path: no broadcasting
            parts = [state_vec, goal_vec, eps_one]
            if self.config.goal_error_features:
                parts.append(self.goal_error_features(state_vec, goal_vec, eps_one))
            if self.config.jacobian_step_features:
                parts.append(self.jacobian_step(state_vec, goal_vec))
            if self.config.ik_step_features:
                parts.append(self.ik_step(state_vec, goal_vec))
            return np.concatenate(parts)
        eps = np.asarray(epsilon, dtype=np.float64)[..., None] * np.ones(
            (*np.shape(state_vec)[:-1], 1))
        parts = [state_vec, goal_vec, eps]
        if self.config.goal_error_features:
            parts.append(self.goal_error_features(state_vec, goal_vec, eps))
        if self.config.jacobian_step_features:
            parts.append(self.jacobian_step(state_vec, goal_vec))
        if self.config.ik_step_features:
            parts.append(self.ik_step(state_vec, goal_vec))
        return np.concatenate(parts, axis=-1)

    def state_and_goal(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state (..., state_dim) and goal (..., goal_dim) parts of a UVFA input, for
        controllers that act on them rather than on the whole input."""
        return obs[..., :self.state_dim], obs[..., self.state_dim:self.state_dim + self.goal_dim]

    def jacobian_step(self, state_vec: np.ndarray, goal_vec: np.ndarray) -> np.ndarray:
        """(..., 6): the damped-least-squares joint step towards the goal, as the action
        in [-1, 1] that would make it under this task's step scale (jacobian_step_features)."""
        cfg = self.config
        state_vec = np.asarray(state_vec, dtype=np.float64)
        error = self.goal_error(state_vec, goal_vec)
        joints = state_vec[..., self.goal_dim:self.goal_dim + NUM_JOINTS]
        jacobian = tool_jacobian(joints)
        if cfg.wrist_coupling:  # wrist_1 follows lift and elbow: the arm the policy drives
            jacobian = self._coupled_jacobian(jacobian, joints)
        step = damped_least_squares(jacobian, error, cfg.jacobian_damping)
        return self._in_action_units(step, error)

    def ik_step(self, state_vec: np.ndarray, goal_vec: np.ndarray) -> np.ndarray:
        """(..., 6): the joint step to the goal's in-limit IK solution nearest the state's
        joints, as the action in [-1, 1] that would make it under this task's step scale
        (ik_step_features); zero where the goal has no in-limit solution."""
        state_vec = np.asarray(state_vec, dtype=np.float64)
        goal_vec = np.asarray(goal_vec, dtype=np.float64)
        lead = np.broadcast_shapes(state_vec.shape[:-1], goal_vec.shape[:-1])
        joints = np.broadcast_to(state_vec[..., self.goal_dim:self.goal_dim + NUM_JOINTS],
                                 (*lead, NUM_JOINTS)).reshape(-1, NUM_JOINTS)
        goal7 = np.broadcast_to(self.decode_pose(goal_vec), (*lead, 7)).reshape(-1, 7)
        poses = np.zeros((len(goal7), 4, 4))
        poses[:, :3, :3] = quat_to_matrix(goal7[:, 3:])
        poses[:, :3, 3] = goal7[:, :3]
        poses[:, 3, 3] = 1.0
        target, _ = self._ik_branches.nearest(poses, joints)
        step = (target - joints).reshape(*lead, NUM_JOINTS)
        return self._in_action_units(step, self.goal_error(state_vec, goal_vec))

    def _in_action_units(self, step: np.ndarray, error: np.ndarray) -> np.ndarray:
        """A joint step (..., 6) in rad as the action that makes it under this task's step
        scale (the same scale as action_to_increment, from the pose error's two norms),
        clipped to [-1, 1]."""
        cfg = self.config
        if cfg.step_scaling == "fixed":
            scale = cfg.action_scale
        else:
            size = (np.linalg.norm(error[..., :3], axis=-1, keepdims=True)
                    + np.linalg.norm(error[..., 3:], axis=-1, keepdims=True))
            scale = np.clip(cfg.step_gain * size, cfg.min_step, cfg.action_scale)
        return np.clip(step / scale, -1.0, 1.0)

    def _coupled_jacobian(self, jacobian: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """The Jacobian of the five driven joints with wrist_1 coupled (its column folded
        into shoulder_lift's and elbow's by the chain rule, then zero), so the damped step
        asks nothing of the joint the action cannot move."""
        rule, h = self.config.wrist_coupling_rule, 1e-6
        lift, elbow = joints[..., 1], joints[..., 2]
        base = coupled_wrist_1(lift, elbow, rule)
        d_lift = (coupled_wrist_1(lift + h, elbow, rule) - base) / h
        d_elbow = (coupled_wrist_1(lift, elbow + h, rule) - base) / h
        out = np.array(jacobian, copy=True)
        wrist = out[..., :, 3]
        out[..., :, 1] += wrist * np.asarray(d_lift)[..., None]
        out[..., :, 2] += wrist * np.asarray(d_elbow)[..., None]
        out[..., :, 3] = 0.0
        return out

    def goal_error_features(self, state_vec: np.ndarray, goal_vec: np.ndarray,
                            eps: np.ndarray) -> np.ndarray:
        """The goal error in the configured units (see TaskConfig.goal_error_units)."""
        clip = self.config.goal_error_clip
        error = self.goal_error(state_vec, goal_vec)
        if self.config.goal_error_units == "epsilon":
            return np.clip(error / eps, -clip, clip)
        if error.ndim == 1 and np.size(eps) == 1:  # the per-step path, in plain floats
            norm_one = max(math.sqrt(float(error @ error)), 1e-12)
            log_one = math.log(norm_one / float(np.reshape(eps, -1)[0]))
            return np.append(error / norm_one, min(max(log_one, -clip), clip))
        norm = np.linalg.norm(error, axis=-1, keepdims=True)
        direction = error / np.maximum(norm, 1e-12)
        log_ratio = np.log(np.maximum(norm, 1e-12) / eps)
        return np.concatenate([direction, np.clip(log_ratio, -clip, clip)], axis=-1)

    def goal_error(self, state_vec: np.ndarray, goal_vec: np.ndarray) -> np.ndarray:
        """(..., 6): goal minus tool position (m) and the rotation vector (rad) taking the
        tool's orientation to the goal's, in base_link."""
        state_vec = np.asarray(state_vec, dtype=np.float64)
        goal_vec = np.asarray(goal_vec, dtype=np.float64)
        tool = self.decode_pose(state_vec[..., :self.goal_dim])
        goal = self.decode_pose(goal_vec)
        if tool.ndim == 1 and goal.ndim == 1:
            return _goal_error_one(tool, goal)
        # q_err = q_goal * conj(q_tool), xyzw; its rotation vector is 2 atan2(|v|, w) v/|v|.
        x1, y1, z1, w1 = np.moveaxis(goal[..., 3:], -1, 0)
        x2, y2, z2, w2 = np.moveaxis(tool[..., 3:] * np.array([-1.0, -1.0, -1.0, 1.0]), -1, 0)
        w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        v = np.stack([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                      w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)
        sign = np.where(w < 0, -1.0, 1.0)[..., None]  # the short way round
        v, w = v * sign, np.abs(w)
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
        angle = 2.0 * np.arctan2(norm, w[..., None])
        rotvec = np.where(norm > 1e-12, v / np.maximum(norm, 1e-300) * angle, 2.0 * v)
        return np.concatenate([goal[..., :3] - tool[..., :3], rotvec], axis=-1)

    # -- distances, success, reward ----------------------------------------------------
    def distances(self, achieved7: np.ndarray, desired7: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(position distance m, orientation distance rad), each (...,)."""
        achieved7 = np.asarray(achieved7, dtype=np.float64)
        desired7 = np.asarray(desired7, dtype=np.float64)
        if achieved7.ndim == 1 and desired7.ndim == 1 and \
                self.config.orientation_distance == "geodesic":
            a, d = achieved7.tolist(), desired7.tolist()  # per-step path: scalar math
            d_pos = math.dist(a[:3], d[:3])
            qa, qd = a[3:], d[3:]
            if qa[0] * qd[0] + qa[1] * qd[1] + qa[2] * qd[2] + qa[3] * qd[3] < 0:
                qd = [-v for v in qd]
            angle = 4.0 * math.atan2(math.dist(qa, qd), math.hypot(*(u + v for u, v in
                                                                    zip(qa, qd, strict=True))))
            return np.float64(d_pos), np.float64(angle)
        d_pos = np.linalg.norm(achieved7[..., :3] - desired7[..., :3], axis=-1)
        if self.config.orientation_distance == "geodesic":
            d_orient = geodesic_angle(achieved7[..., 3:7], desired7[..., 3:7])
        else:
            diff = wrap_angle(quat_to_rpy(achieved7[..., 3:7]) - quat_to_rpy(desired7[..., 3:7]))
            d_orient = np.linalg.norm(diff, axis=-1)
        return d_pos, d_orient

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray,
                       epsilon: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(reward, success) for poses (..., 7) at precision ``epsilon``; vectorized so
        replay relabelling never calls back into the arm."""
        d_pos, d_orient = self.distances(achieved, desired)
        eps = np.asarray(epsilon, dtype=np.float64)
        success = (d_pos <= eps) & (d_orient <= eps)
        if self.config.reward == "dense" and self.config.dense_shape == "log":
            penalty = -(self.config.position_weight * np.log1p(d_pos / eps)
                        + self.config.orientation_weight * np.log1p(d_orient / eps))
        elif self.config.reward == "dense":
            penalty = -(self.config.position_weight * d_pos
                        + self.config.orientation_weight * d_orient)
        else:
            penalty = np.full(np.shape(success), self.config.sparse_penalty)
        return np.where(success, 1.0, penalty), success

    # -- actions -----------------------------------------------------------------------
    def step_scale(self, achieved7: np.ndarray | None, desired7: np.ndarray | None) -> float:
        """Rad of joint change of an action of 1 with the tool at ``achieved7`` and the goal
        at ``desired7`` (both needed only with goal_distance step scaling)."""
        cfg = self.config
        if cfg.step_scaling == "fixed":
            return cfg.action_scale
        if achieved7 is None or desired7 is None:
            raise ValueError("goal_distance step scaling needs the tool pose and the goal")
        d_pos, d_orient = self.distances(achieved7, desired7)
        return float(min(max(cfg.step_gain * (d_pos + d_orient), cfg.min_step),
                         cfg.action_scale))

    def action_to_increment(self, action: np.ndarray, joints: np.ndarray,
                            achieved7: np.ndarray | None = None,
                            desired7: np.ndarray | None = None) -> np.ndarray:
        """Joint increment (6,) rad for a policy action (6,) in [-1, 1] at joints (6,),
        with the tool at ``achieved7`` and the goal at ``desired7`` (poses (7,); read only
        by goal_distance step scaling).

        With the wrist coupling, wrist_1's increment is whatever brings it to the coupled
        angle of the new shoulder_lift and elbow targets (the action's 4th value is
        ignored), cut to this step's scale: when |a_2 + a_3| > 1 the wrist catches up on the
        next step.
        """
        scale = self.step_scale(achieved7, desired7)
        increment = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        increment *= scale
        if self.config.wrist_coupling:
            lift = min(max(joints[1] + increment[1], _LIMITS[1][0]), _LIMITS[1][1])
            elbow = min(max(joints[2] + increment[2], _LIMITS[2][0]), _LIMITS[2][1])
            wrist = min(max(coupled_wrist_1(lift, elbow, self.config.wrist_coupling_rule),
                            _LIMITS[3][0]), _LIMITS[3][1])
            increment[3] = min(max(wrist - joints[3], -scale), scale)
        return increment


    def action_to_increments(self, actions: np.ndarray, joints: np.ndarray,
                             achieved7: np.ndarray, desired7: np.ndarray) -> np.ndarray:
        """``action_to_increment`` for k arms at once: actions, joints (k, 6), poses (k, 7).

        The same rules as the one-arm path (a test holds the two equal), as numpy arrays, so
        vectorized rollouts pay for the Python once per step, not once per arm."""
        cfg = self.config
        actions = np.minimum(np.maximum(np.asarray(actions, dtype=np.float64), -1.0), 1.0)
        if cfg.step_scaling == "fixed":
            scale = np.full((len(actions), 1), cfg.action_scale)
        else:
            d_pos, d_orient = self.distances(achieved7, desired7)
            scale = np.clip(cfg.step_gain * (d_pos + d_orient), cfg.min_step,
                            cfg.action_scale)[:, None]
        increment = actions * scale
        if cfg.wrist_coupling:
            lift = np.clip(joints[:, 1] + increment[:, 1], _LIMITS[1][0], _LIMITS[1][1])
            elbow = np.clip(joints[:, 2] + increment[:, 2], _LIMITS[2][0], _LIMITS[2][1])
            wrist = np.clip(coupled_wrist_1(lift, elbow, cfg.wrist_coupling_rule),
                            _LIMITS[3][0], _LIMITS[3][1])
            increment[:, 3] = np.clip(wrist - joints[:, 3], -scale[:, 0], scale[:, 0])
        return increment

def _goal_error_one(tool: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """ReachTask.goal_error for one pose pair (7,), (7,): the per-step path in plain floats
    (the batch path's ufuncs on 4 numbers cost ~10x more); the same formulas."""
    tx, ty, tz, qx2, qy2, qz2, w2 = tool.tolist()
    gx, gy, gz, x1, y1, z1, w1 = goal.tolist()
    x2, y2, z2 = -qx2, -qy2, -qz2  # conj(q_tool)
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    v = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]
    if w < 0:  # the short way round
        v, w = [-c for c in v], -w
    norm = math.hypot(*v)
    if norm > 1e-12:
        scale = 2.0 * math.atan2(norm, w) / norm
        rotvec = [c * scale for c in v]
    else:
        rotvec = [2.0 * c for c in v]
    return np.array([gx - tx, gy - ty, gz - tz, *rotvec])
