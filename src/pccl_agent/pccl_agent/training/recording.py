"""What an arm did, into a rosbag2 MCAP recording (``pccl_msgs_py.bags``): ``--record-bag``.

Recording wraps the arm, so the stepping loop (``rollout``, ``batch_rollout``, the serving
reacher) stays the one it always is and a recorded run takes the same steps as one that is
not recorded. Two ways to lay the messages out in time:

- ``EpisodeRecorder`` (evaluate, train's evaluations): in process there is no clock worth
  keeping, so each episode is written after it ends on the episode's own time, one control
  period a step, episodes one after the other. Arms stepped together (``ArmBatch``) are
  written in goal order, so a batched evaluation reads like a sequential one.
- ``LiveRecorder`` (serve): each message as it happens, stamped by the wall clock.

ROS-free: the agent records the contract's messages without rclpy.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pccl_agent.task.goals import Goal
from pccl_msgs_py.arm import Arm, ArmState
from pccl_msgs_py.bags import BagWriter

EPISODE_GAP_STEPS = 3
"""Control periods of stillness between two recorded episodes, so playback shows a pause."""


@dataclass
class Trajectory:
    """One episode as the arm answered it: row 0 is the reset state; command k led to row
    k + 1."""

    joints: list[np.ndarray] = field(default_factory=list)  # (6,) each
    pose7: list[np.ndarray] = field(default_factory=list)  # (7,) tool0 position + quat xyzw
    commands: list[np.ndarray] = field(default_factory=list)  # (6,) increments

    def add(self, joints: np.ndarray, pose7: np.ndarray,
            command: np.ndarray | None = None) -> None:
        if command is not None:
            self.commands.append(np.array(command, dtype=np.float64))
        self.joints.append(np.array(joints, dtype=np.float64))
        self.pose7.append(np.array(pose7, dtype=np.float64))


def _pose7(state: ArmState) -> np.ndarray:
    return np.concatenate([state.ee_position, state.ee_quat_xyzw])


class RecordingArm:
    """An ``Arm`` that tells ``on_state(state, command)`` about every answer it passes on
    (``command`` None for a reset); everything else goes to the wrapped arm."""

    def __init__(self, arm: Arm, on_state: Callable[[ArmState, np.ndarray | None], None]
                 ) -> None:
        self._arm = arm
        self._on_state = on_state

    def reset(self) -> ArmState:
        state = self._arm.reset()
        self._on_state(state, None)
        return state

    def step(self, increment: np.ndarray) -> ArmState:
        state = self._arm.step(increment)
        self._on_state(state, increment)
        return state

    def wait_until_ready(self, timeout_s: float) -> None:
        self._arm.wait_until_ready(timeout_s)

    def close(self) -> None:
        self._arm.close()

    def __getattr__(self, name: str) -> Any:  # true_tool_pose7 and the like
        return getattr(self._arm, name)


class RecordingArmBatch:
    """An ``ArmBatch`` whose episodes are kept, one ``Trajectory`` per reset of an arm."""

    def __init__(self, batch: Any, recorder: EpisodeRecorder) -> None:
        self._batch = batch
        self._recorder = recorder
        self.n = batch.n

    def reset(self, indices: np.ndarray) -> Any:
        reading = self._batch.reset(indices)
        for row, i in enumerate(np.asarray(indices).tolist()):
            self._recorder.begin(i).add(reading.joint_positions[row], reading.pose7[row])
        return reading

    def step(self, indices: np.ndarray, increments: np.ndarray) -> Any:
        reading = self._batch.step(indices, increments)
        for row, i in enumerate(np.asarray(indices).tolist()):
            self._recorder.current[i].add(reading.joint_positions[row], reading.pose7[row],
                                          increments[row])
        return reading

    def __getattr__(self, name: str) -> Any:
        return getattr(self._batch, name)


def reach_values(success: bool, steps: int, pos_err: float, orient_err: float,
                 epsilon: float, max_steps: int) -> tuple[str, str, dict[str, str]]:
    """(severity, message, values) of a ``pccl/reach_result`` for an episode, with the keys
    ``serve`` publishes that an episode in process has."""
    outcome = "reached" if success else "budget_exhausted"
    message = (f"reached in {steps} steps" if success
               else f"not within {epsilon:g} after {steps} steps")
    return ("OK" if success else "WARN"), message, {
        "success": "true" if success else "false", "steps": str(int(steps)),
        "position_error_m": repr(float(pos_err)),
        "orientation_error_rad": repr(float(orient_err)), "epsilon": repr(float(epsilon)),
        "outcome": outcome, "max_steps": str(int(max_steps))}


class EpisodeRecorder:
    """Episodes kept while they run and written, each on its own time, when they end.

    ``wrap`` / ``wrap_batch`` give the arm to run episodes on; after each episode (or each
    batch of them) ``take()`` hands back the trajectories since the last call, in goal
    order, and ``write`` puts one into the bag beside its goal, epsilon and result.
    """

    def __init__(self, writer: BagWriter, step_s: float, start_ns: int | None = None) -> None:
        if not step_s > 0:
            raise ValueError(f"step_s must be > 0, got {step_s}")
        self.writer = writer
        self.step_ns = round(step_s * 1e9)
        self.t_ns = time.time_ns() if start_ns is None else int(start_ns)
        self.current: dict[int, Trajectory] = {}
        self._started: list[Trajectory] = []
        self._epsilon: float | None = None
        self.episodes = 0

    def begin(self, index: int) -> Trajectory:
        """A new trajectory for arm ``index`` (its previous one is finished). Trajectories
        are kept in the order they began: a batch resets its arms in goal order."""
        trajectory = Trajectory()
        self.current[index] = trajectory
        self._started.append(trajectory)
        return trajectory

    def wrap(self, arm: Arm) -> RecordingArm:
        """``arm`` recording into trajectory 0."""
        def on_state(state: ArmState, command: np.ndarray | None) -> None:
            trajectory = self.begin(0) if command is None else self.current[0]
            trajectory.add(state.joint_positions, _pose7(state), command)

        return RecordingArm(arm, on_state)

    def wrap_batch(self, batch: Any) -> RecordingArmBatch:
        """``batch`` recording one trajectory per arm and reset."""
        return RecordingArmBatch(batch, self)

    def take(self) -> list[Trajectory]:
        """Every trajectory begun since the last call, in the order they began (a batch: in
        goal order)."""
        out = self._started
        self._started, self.current = [], {}
        return out

    def write(self, trajectory: Trajectory, goal: Goal, epsilon: float, success: bool,
              pos_err: float, orient_err: float, max_steps: int) -> None:
        """One episode: epsilon (when it changed), the goal and the reset state at its
        start, then each command and the state that answered it a control period apart,
        and the result with the last state."""
        w, t = self.writer, self.t_ns
        if self._epsilon is None or epsilon != self._epsilon:
            w.epsilon(t, epsilon)
            self._epsilon = epsilon
        w.goal(t, goal.position, goal.quat_xyzw)
        for k, (joints, pose7) in enumerate(zip(trajectory.joints, trajectory.pose7,
                                                strict=True)):
            t = self.t_ns + k * self.step_ns
            if k > 0:
                w.command(t - self.step_ns + 1, trajectory.commands[k - 1])
            w.joint_state(t, joints)
            w.tool_pose(t, pose7[:3], pose7[3:])
        steps = len(trajectory.commands)
        w.reach_result(t, *reach_values(success, steps, pos_err, orient_err, epsilon,
                                        max_steps))
        self.t_ns = t + EPISODE_GAP_STEPS * self.step_ns
        self.episodes += 1

    def write_all(self, goals: list[Goal], epsilon: float, results: list[Any],
                  max_steps: int) -> None:
        """``take()`` paired with ``goals`` and their ``EpisodeResult``s, written in order."""
        trajectories = self.take()
        if len(goals) == 1 and len(trajectories) > 1:
            trajectories = trajectories[-1:]  # an episode run again (the arm went silent)
        if len(trajectories) != len(goals) or len(results) != len(goals):
            raise RuntimeError(f"recorded {len(trajectories)} episodes for {len(goals)} goals "
                               f"and {len(results)} results")
        for trajectory, goal, r in zip(trajectories, goals, results, strict=True):
            self.write(trajectory, goal, epsilon, r.success, r.final_pos_err,
                       r.final_orient_err, max_steps)


class LiveRecorder:
    """Messages written as they happen, on the wall clock (``serve``)."""

    def __init__(self, writer: BagWriter, clock_ns: Callable[[], int] = time.time_ns) -> None:
        self.writer = writer
        self.clock_ns = clock_ns

    def wrap(self, arm: Arm) -> RecordingArm:
        """``arm``, each command and answer written when the answer comes."""
        def on_state(state: ArmState, command: np.ndarray | None) -> None:
            t = self.clock_ns()
            if command is not None:
                self.writer.command(t, command)
            self.writer.joint_state(t, state.joint_positions)
            self.writer.tool_pose(t, state.ee_position, state.ee_quat_xyzw)

        return RecordingArm(arm, on_state)

    def goal(self, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        self.writer.goal(self.clock_ns(), position, quat_xyzw)

    def epsilon(self, value: float) -> None:
        self.writer.epsilon(self.clock_ns(), value)

    def reach_result(self, severity: str, message: str, values: dict[str, str],
                     name: str = "") -> None:
        self.writer.reach_result(self.clock_ns(), severity, message, values, name)
