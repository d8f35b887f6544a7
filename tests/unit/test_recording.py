"""``--record-bag`` without ROS (``pccl_agent.training.recording``): recorded episodes take
the steps unrecorded ones take, lie one after another on their own time, command before
answer, and arms stepped together come out in goal order."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pccl_agent.config import ExperimentConfig
from pccl_agent.task.goals import Goal
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.batch_rollout import run_episodes
from pccl_agent.training.recording import EPISODE_GAP_STEPS, EpisodeRecorder, LiveRecorder
from pccl_agent.training.rollout import run_episode
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.bags import BagWriter, read_bag


class LineArm:
    """A fake arm: joint k moves by the increment; the tool sits at (q0, q1, q2)."""

    def __init__(self) -> None:
        self.q = np.zeros(6)
        self.steps = 0

    def _state(self) -> ArmState:
        return ArmState(self.q.copy(), self.q[:3].copy(), np.array([0.0, 0.0, 0.0, 1.0]),
                        self.steps)

    def reset(self) -> ArmState:
        self.q = np.zeros(6)
        return self._state()

    def step(self, increment: np.ndarray) -> ArmState:
        self.q = self.q + increment
        self.steps += 1
        return self._state()

    def wait_until_ready(self, timeout_s: float) -> None: ...
    def close(self) -> None: ...


class Reading:
    def __init__(self, q: np.ndarray) -> None:
        self.joint_positions = q.copy()
        self.pose7 = np.concatenate([q[:, :3], np.tile([0.0, 0.0, 0.0, 1.0], (len(q), 1))],
                                    axis=1)


class LineBatch:
    """n LineArms stepped by index."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.q = np.zeros((n, 6))

    def reset(self, indices: np.ndarray) -> Reading:
        self.q[indices] = 0.0
        return Reading(self.q[indices])

    def step(self, indices: np.ndarray, increments: np.ndarray) -> Reading:
        self.q[indices] += increments
        return Reading(self.q[indices])


class FixedAgent:
    """Always the same action: the episodes are fixed, so recorded and not can be compared."""

    def act(self, obs: np.ndarray, explore: bool = False, rng=None) -> np.ndarray:
        return np.full((*obs.shape[:-1], 6), 0.3)


def goal(x: float) -> Goal:
    return Goal(np.zeros(6), np.array([x, x, x]), np.array([0.0, 0.0, 0.0, 1.0]))


def setup() -> tuple[ReachTask, FixedAgent]:
    config = ExperimentConfig()
    config.task.max_steps = 6
    return ReachTask(config.task), FixedAgent()


def test_recorded_episodes_are_the_unrecorded_ones_laid_out_in_time(tmp_path: Path) -> None:
    task, agent = setup()
    goals = [goal(0.05), goal(0.5)]
    plain = [run_episode(task, agent, LineArm(), g, 0.05, False, None, False) for g in goals]
    with BagWriter(tmp_path / "bag") as writer:
        recorder = EpisodeRecorder(writer, step_s=0.6, start_ns=10**9)
        arm = recorder.wrap(LineArm())
        for g, expected in zip(goals, plain, strict=True):
            r = run_episode(task, agent, arm, g, 0.05, False, None, False)
            assert (r.success, r.steps, r.final_pos_err) == (expected.success, expected.steps,
                                                             expected.final_pos_err)
            recorder.write_all([g], 0.05, [r], task.config.max_steps)
    messages = list(read_bag(tmp_path / "bag"))
    results = [m for m in messages if m.topic == "pccl/reach_result"]
    assert [m.fields["values"]["steps"] for m in results] == [str(r.steps) for r in plain]
    assert [m.fields["level"] for m in results] == [0 if r.success else 1 for r in plain]
    joints = [m for m in messages if m.topic == "joint_states"]
    commands = [m for m in messages if m.topic == "pccl/joint_increment"]
    assert len(joints) == sum(r.steps + 1 for r in plain)
    assert len(commands) == sum(r.steps for r in plain)
    step_ns = 600_000_000
    first = plain[0].steps
    assert [m.t_ns for m in joints[:first + 1]] == [10**9 + k * step_ns for k in range(first + 1)]
    second_start = 10**9 + (first + EPISODE_GAP_STEPS) * step_ns
    assert joints[first + 1].t_ns == second_start
    goals_seen = [m for m in messages if m.topic == "pccl/goal"]
    assert [m.t_ns for m in goals_seen] == [10**9, second_start]
    assert all(c.t_ns < j.t_ns for c, j in zip(commands[:first], joints[1:first + 1],
                                                strict=True))
    assert [m.topic for m in messages].count("pccl/epsilon") == 1  # written when it changes


def test_a_batch_comes_out_in_goal_order(tmp_path: Path) -> None:
    task, agent = setup()
    goals = [goal(x) for x in (0.05, 0.5, 0.1, 0.9, 0.3)]  # different lengths, two chunks
    with BagWriter(tmp_path / "bag") as writer:
        recorder = EpisodeRecorder(writer, step_s=0.6, start_ns=0)
        batch = recorder.wrap_batch(LineBatch(3))
        results = [r for i in range(0, len(goals), 3)
                   for r in run_episodes(task, agent, batch, goals[i:i + 3], 0.05, False,
                                         None, False)]
        recorder.write_all(goals, 0.05, results, task.config.max_steps)
    messages = list(read_bag(tmp_path / "bag"))
    seen = [m.fields["position"][0] for m in messages if m.topic == "pccl/goal"]
    assert seen == [0.05, 0.5, 0.1, 0.9, 0.3]
    steps = [int(m.fields["values"]["steps"]) for m in messages
             if m.topic == "pccl/reach_result"]
    assert steps == [r.steps for r in results]
    assert recorder.episodes == 5


def test_live_recording_writes_as_it_happens(tmp_path: Path) -> None:
    clock = iter(range(100, 10_000, 100))
    with BagWriter(tmp_path / "bag") as writer:
        live = LiveRecorder(writer, clock_ns=lambda: next(clock))
        live.epsilon(0.02)
        live.goal([0.3, 0.0, 0.4], [0.0, 0.0, 0.0, 1.0])
        arm = live.wrap(LineArm())
        arm.reset()
        arm.step(np.full(6, 0.1))
        live.reach_result("WARN", "pre-empted", {"outcome": "preempted"})
    topics = [(m.topic, m.t_ns) for m in read_bag(tmp_path / "bag")]
    assert topics == [("pccl/epsilon", 100), ("pccl/goal", 200), ("joint_states", 300),
                      ("pccl/ee_pose", 300), ("pccl/joint_increment", 400),
                      ("joint_states", 400), ("pccl/ee_pose", 400),
                      ("pccl/reach_result", 500)]
