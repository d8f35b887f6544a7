"""serve: a tiny trained policy reaching goals from pccl/goal, over DDS, against the sim.

The ROS tests start ``python -m pccl_agent.apps.serve`` (``--arm sim``: it starts its own
sim_node; ``--arm attach``: the test starts one) on the test's ROS domain and talk to it
from an rclpy client in this process (own Context, EventsExecutor spun from this thread).
The client also listens to ``pccl/joint_increment`` and ``joint_states``, so it sees every
command the serve node sends and every state the arm reports. Every wait is bounded, and
``node_processes`` always ends what was started. An untrained policy rarely succeeds, so
the reaches use a tiny epsilon: each runs its full step budget (timing is deterministic)
and the checks are on steps, errors and their agreement with the sim's FK.

The reacher itself is checked without ROS in tests/unit/test_reacher.py.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pccl_agent.apps import serve, train
from pccl_agent.serving.reacher import BUDGET_EXHAUSTED, PREEMPTED, REACHED
from pccl_agent.task.goals import Goal, GoalSampler
from pccl_agent.training.policy import TrainedPolicy, load_policy
from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.kinematics import UR5eKinematics

EXAMPLE = Path(__file__).parents[2] / "examples" / "push_and_grasp_client.py"
DISCOVERY_TIMEOUT_S = 30.0
RESULT_TIMEOUT_S = 30.0
WARMUP_TRY_S = 1.0
MAX_STEPS = 150
ARM_TIMEOUT_S = 2.0
TINY_EPSILON = "0.001"
KIN = UR5eKinematics()
DOWN = (1.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One epoch of a small-network inproc run: a real (if untrained) checkpoint."""
    path = tmp_path_factory.mktemp("serve") / "run"
    rc = train.main(["--preset", "paper", "--transport", "inproc", "--epochs", "1",
                     "--episodes-per-epoch", "1",
                     "--eval-every", "1", "--eval-goals", "1", "--buffer-size", "1000",
                     "--run-dir", str(path), "--no-progress",
                     "--set", "ddpg.hidden=[32,32]", "--set", "ddpg.updates_per_epoch=2",
                     "--set", "train.tensorboard=false"])
    assert rc == 0
    return path


@pytest.fixture(scope="module")
def policy(run_dir: Path) -> TrainedPolicy:
    return load_policy(run_dir)


def far_goals(n: int, seed: int) -> list[Goal]:
    """Sampler goals (reachable, valid) at least 0.3 m from the initial tool position."""
    start = KIN.fk(PAPER_INITIAL_POSE).position
    sampler = GoalSampler(kinematics=KIN, seed=seed)
    goals: list[Goal] = []
    while len(goals) < n:
        goal = sampler.sample()
        if np.linalg.norm(goal.position - start) > 0.3:
            goals.append(goal)
    return goals


# -- arguments ------------------------------------------------------------------------------
@pytest.mark.parametrize("args", [
    ("--epsilon", "0"), ("--epsilon", "nan"), ("--max-steps", "0"), ("--queue-size", "0"),
    ("--arm", "attach", "--arm-mode", "dynamic"), ("--box", "0,0,0,1,1"),
    ("--arm", "attach", "--standin"), ("--standin", "--arm-mode", "kinematic"),
    ("--box", "0,0,0,a,1,1"), ("--arm-timeout", "-1"),
])
def test_bad_arguments_exit_2(args: tuple[str, ...], run_dir: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    assert serve.main(["--checkpoint", str(run_dir), *args]) == serve.EXIT_USAGE
    assert capsys.readouterr().err.startswith("serve: ")


def test_unusable_checkpoint_or_workspace_exit_2(run_dir: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert serve.main(["--checkpoint", str(tmp_path / "nowhere")]) == serve.EXIT_USAGE
    assert "cannot load the policy" in capsys.readouterr().err
    assert serve.main(["--checkpoint", str(run_dir), "--box", "0,0,1,1,1,0"]) == 2
    assert "bad workspace" in capsys.readouterr().err


def test_without_a_checkpoint_serve_takes_the_shipped_policy() -> None:
    assert serve.build_parser().parse_args([]).checkpoint is None


def test_defaults_come_from_the_run(policy: TrainedPolicy) -> None:
    args = serve.build_parser().parse_args(["--checkpoint", "x"])
    settings = serve.resolve_settings(args, policy.config)
    assert settings.epsilon == policy.final_precision == 0.05
    assert settings.max_steps == policy.config.task.max_steps == 100
    assert (settings.goal_policy, settings.reset_each_goal) == ("queue", False)
    workspace = serve.resolve_workspace(args, policy.config)
    assert workspace.table_height == policy.config.goals.table_height
    assert workspace.min_clearance == policy.config.goals.min_clearance
    args = serve.build_parser().parse_args(["--checkpoint", "x", "--epsilon", "0.02",
                                            "--max-steps", "7", "--box", "0,0,0,1,1,1"])
    assert serve.resolve_settings(args, policy.config).epsilon == 0.02
    assert serve.resolve_settings(args, policy.config).max_steps == 7
    assert serve.resolve_workspace(args, policy.config).box_upper == (1.0, 1.0, 1.0)


def test_standin_makes_the_sim_child_the_experiments_stand_in(policy: TrainedPolicy) -> None:
    from pccl_agent.config import REAL_ROBOT_STANDIN
    from pccl_agent.transports.graph import sim_node_args

    args = serve.build_parser().parse_args(["--checkpoint", "x", "--standin"])
    child = serve.sim_child_config(policy.config, args, [])
    assert child.train.arm_mode == "dynamic"
    ros_args = " ".join(sim_node_args(child, 0))
    assert f"position_noise_std:={REAL_ROBOT_STANDIN['position_noise_std']}" in ros_args
    assert f"actuation_delay_s:={REAL_ROBOT_STANDIN['actuation_delay_s']}" in ros_args
    plain = serve.sim_child_config(policy.config, serve.build_parser().parse_args([]), [])
    assert "position_noise_std" not in " ".join(sim_node_args(plain, 0))
    assert policy.config.train.position_noise_std == 0.0  # the run's own config is untouched


def test_a_namespace_remap_reaches_the_sim_child() -> None:
    assert serve.namespace_remap(["--ros-args", "-r", "__ns:=/arm2"]) == "/arm2"
    assert serve.namespace_remap(["--ros-args", "--remap", "__ns:=/a", "-r", "x:=y"]) == "/a"
    assert serve.namespace_remap(["--ros-args", "-r", "pccl/goal:=goal"]) is None
    assert serve.namespace_remap([]) is None


def test_help_documents_the_result_message(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        serve.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("--checkpoint", "--epsilon", "--max-steps", "--arm", "--arm-mode",
                 "--goal-policy", "--namespace", "base_link", "goal_stamp_ns", "success",
                 "steps", "position_error_m", "orientation_error_rad", "epsilon", "queue",
                 "preempt", "ERROR"):
        assert word in text, word


# -- over DDS -------------------------------------------------------------------------------
class ServeClient:
    """An external goal source, plus eyes on the arm's commands and states."""

    def __init__(self, procs: list[subprocess.Popen], namespace: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from pccl_msgs_py import contract
        from pccl_msgs_py.qos import STATUS_QOS
        from pccl_msgs_py.spinning import make_executor

        self.procs = procs
        self.context = rclpy.Context()
        rclpy.init(context=self.context)  # after ros_domain set ROS_DOMAIN_ID
        self.node = rclpy.create_node("serve_test_client", namespace=namespace,
                                      context=self.context)
        self.executor = make_executor(self.node, context=self.context)
        self.goal_pub = self.node.create_publisher(PoseStamped, contract.GOAL_TOPIC,
                                                   STATUS_QOS)
        self.results: dict[int, DiagnosticStatus] = {}
        self.order: list[int] = []
        self.commands: list[JointState] = []
        self.joints: list[JointState] = []
        self.result_sub = self.node.create_subscription(
            DiagnosticStatus, contract.REACH_RESULT_TOPIC, self._on_result, STATUS_QOS)
        # Deep reader histories: this process may fall behind a fast lockstep for a moment.
        observer_qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.VOLATILE)
        self.node.create_subscription(JointState, contract.JOINT_INCREMENT_TOPIC,
                                      self.commands.append, observer_qos)
        self.node.create_subscription(JointState, contract.JOINT_STATES_TOPIC,
                                      self.joints.append, observer_qos)
        self._next_stamp_ns = time.time_ns()

    def _on_result(self, msg) -> None:
        stamp = int(values_of(msg)["goal_stamp_ns"])
        assert stamp not in self.results, f"two results for goal {stamp}"
        self.results[stamp] = msg
        self.order.append(stamp)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin_until(self, cond: Callable[[], bool], what: str, timeout: float) -> None:
        from pccl_msgs_py.spinning import spin_until

        deadline = time.monotonic() + timeout
        while not cond():
            for proc in self.procs:
                if proc.poll() is not None:
                    _, err = proc.communicate(timeout=5)
                    pytest.fail(f"{proc.args[2]} exited (rc {proc.returncode}) before {what}:"
                                f"\n{err[-3000:]}")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                pytest.fail(f"timed out after {timeout} s waiting for {what}")
            spin_until(self.executor, cond, min(0.2, remaining))

    def spin_for(self, seconds: float) -> None:
        from pccl_msgs_py.spinning import spin_until

        spin_until(self.executor, lambda: False, seconds)

    def send(self, position, quat=DOWN, frame: str = "base_link") -> int:
        from pccl_msgs_py.conversions import ns_to_stamp, pose_msg

        self._next_stamp_ns = max(self._next_stamp_ns + 1, time.time_ns())
        self.goal_pub.publish(pose_msg(np.asarray(position, dtype=np.float64),
                                       np.asarray(quat, dtype=np.float64),
                                       ns_to_stamp(self._next_stamp_ns), frame_id=frame))
        return self._next_stamp_ns

    def send_goal(self, goal: Goal) -> int:
        return self.send(goal.position, goal.quat_xyzw)

    def result(self, stamp: int, timeout: float = RESULT_TIMEOUT_S):
        self.spin_until(lambda: stamp in self.results, f"the result of goal {stamp}", timeout)
        return self.results[stamp]

    def connect(self) -> None:
        """Discovery, then a warm-up: the first exchange after matching may be lost
        (GOTCHAS). A NaN goal is cheap to retry: it is rejected without moving the arm."""
        self.spin_until(lambda: self.goal_pub.get_subscription_count() > 0
                        and self.result_sub.get_publisher_count() > 0,
                        "discovery of serve (pccl/goal, pccl/reach_result)", DISCOVERY_TIMEOUT_S)
        for _ in range(int(DISCOVERY_TIMEOUT_S / WARMUP_TRY_S)):
            stamp = self.send((math.nan, 0.0, 0.3))
            deadline = time.monotonic() + WARMUP_TRY_S
            while stamp not in self.results and time.monotonic() < deadline:
                self.spin_for(0.05)
            if stamp in self.results:
                return
        pytest.fail("serve never answered a goal")

    def idle_positions(self) -> np.ndarray:
        """The arm's joints from an idle joint_states (published when no command came for
        0.5 s) that arrives after this call."""
        from pccl_msgs_py.conversions import joint_positions_from_msg, stamp_to_ns

        n = len(self.joints)
        commanded = {stamp_to_ns(c.header.stamp) for c in self.commands}
        fresh = lambda: [m for m in self.joints[n:]  # noqa: E731
                         if stamp_to_ns(m.header.stamp) not in commanded]
        self.spin_until(lambda: bool(fresh()), "an idle joint_states", 5.0)
        return joint_positions_from_msg(fresh()[-1])


def private_namespace(domain: int) -> str:
    """A namespace no other test session uses: concurrent pytest sessions can draw the same
    ROS domain (conftest spreads them over 8 ranges), and their arms must not meet ours."""
    return f"/serve_test_{os.getpid()}_{domain}"


def values_of(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def joints_of(values: dict[str, str], which: str) -> np.ndarray:
    """The ``final`` or ``start`` joint positions (6,) of a result's values."""
    q = np.array([float(x) for x in values[f"{which}_joint_positions"].split(",")])
    assert q.shape == (6,) and np.all(np.isfinite(q))
    return q


def check_reach_result(status, goal: Goal, task, epsilon: float, max_steps: int
                       ) -> dict[str, str]:
    """Level, outcome, steps and errors agree with each other and with the sim's FK."""
    from diagnostic_msgs.msg import DiagnosticStatus

    v = values_of(status)
    assert v["outcome"] in (REACHED, BUDGET_EXHAUSTED, PREEMPTED), v
    assert float(v["epsilon"]) == epsilon and int(v["max_steps"]) == max_steps
    assert v["goal_frame_id"] == "base_link"
    steps = int(v["steps"])
    pos_err, orient_err = float(v["position_error_m"]), float(v["orientation_error_rad"])
    assert math.isfinite(pos_err) and math.isfinite(orient_err)
    success = v["success"] == "true"
    assert success == (pos_err <= epsilon and orient_err <= epsilon)
    assert (status.level == DiagnosticStatus.OK) == (v["outcome"] == REACHED) == success
    if v["outcome"] == BUDGET_EXHAUSTED:
        assert status.level == DiagnosticStatus.WARN and steps == max_steps
    elif v["outcome"] == PREEMPTED:
        assert status.level == DiagnosticStatus.WARN and 0 <= steps < max_steps
    # The errors are those of the final arm state (FK of its joints, as the sim computes).
    assert int(v["final_stamp_ns"]) > 0
    pose = KIN.fk(joints_of(v, "final"))
    d_pos, d_orient = task.distances(np.concatenate([pose.position, pose.quat_xyzw]),
                                     np.concatenate([goal.position, goal.quat_xyzw]))
    assert pos_err == pytest.approx(float(d_pos), abs=1e-9)
    assert orient_err == pytest.approx(float(d_orient), abs=1e-9)
    return v


def check_rejected(status, words: str) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    v = values_of(status)
    assert status.level == DiagnosticStatus.ERROR, status
    assert v["outcome"] == "rejected" and v["success"] == "false" and v["steps"] == "0"
    assert status.message.startswith("goal rejected") and words in status.message, \
        status.message
    assert math.isnan(float(v["position_error_m"])) and v["final_stamp_ns"] == ""
    assert v["final_joint_positions"] == v["start_joint_positions"] == ""


BAD_GOALS = (
    # (what, position, quaternion, frame, words in the reason)
    ("nan position", (math.nan, -0.3, 0.3), DOWN, "base_link", "non-finite"),
    ("nan quaternion", (0.4, -0.3, 0.3), (math.nan, 0.0, 0.0, 1.0), "base_link", "non-finite"),
    ("non-unit quaternion", (0.4, -0.3, 0.3), (0.0, 0.0, 0.0, 2.0), "base_link", "norm"),
    ("zero quaternion", (0.4, -0.3, 0.3), (0.0, 0.0, 0.0, 0.0), "base_link", "norm"),
    ("frame map", (0.4, -0.3, 0.3), DOWN, "map", "frame_id 'map'"),
    ("empty frame", (0.4, -0.3, 0.3), DOWN, "", "frame_id empty"),
    ("far outside reach", (3.0, 0.0, 0.3), DOWN, "base_link", "beyond the arm's reach"),
    ("below the table", (0.4, -0.3, -0.1), DOWN, "base_link", "below the table"),
)


@pytest.mark.ros
def test_serve_with_its_own_sim_queues_rejects_and_serves_the_example(
        run_dir: Path, policy: TrainedPolicy, ros_domain: int, node_processes,
        tmp_path: Path) -> None:
    ns = private_namespace(ros_domain)
    proc = node_processes.start(
        "pccl_agent.apps.serve", "--checkpoint", str(run_dir), "--arm", "sim", "--arm-mode",
        "kinematic", "--max-steps", str(MAX_STEPS), "--epsilon", TINY_EPSILON,
        "--queue-size", "2", "--log-dir", str(tmp_path), "--namespace", ns)
    client = ServeClient([proc], ns)
    try:
        client.connect()
        task, eps = policy.task, float(TINY_EPSILON)
        q_idle = client.idle_positions()  # the sim's own report, between commands
        np.testing.assert_array_equal(q_idle, PAPER_INITIAL_POSE)

        # Queue: G1 runs; G2 and G3 wait; G4 finds the queue (size 2) full.
        goals = far_goals(4, seed=11)
        n_cmd = len(client.commands)
        s1 = client.send_goal(goals[0])
        client.spin_until(lambda: len(client.commands) >= n_cmd + 3, "G1's first commands",
                          RESULT_TIMEOUT_S)
        s2, s3, s4 = (client.send_goal(g) for g in goals[1:])
        check_rejected(client.result(s4), "queue full")
        results = [values_of(client.result(s)) for s in (s1, s2, s3)]
        assert [s for s in client.order if s in (s1, s2, s3)] == [s1, s2, s3]
        for s, goal in zip((s1, s2, s3), goals, strict=False):
            v = check_reach_result(client.results[s], goal, task, eps, MAX_STEPS)
            assert v["outcome"] == BUDGET_EXHAUSTED  # queued goals are never pre-empted
        # No reset: each goal starts exactly where the arm was (idle, or the last goal's end).
        np.testing.assert_array_equal(joints_of(results[0], "start"), q_idle)
        for before, after in itertools.pairwise(results):
            np.testing.assert_array_equal(joints_of(after, "start"), joints_of(before, "final"))
        assert not np.array_equal(joints_of(results[0], "final"), q_idle)

        # Bad goals: each rejected with its reason; no command is sent, nothing moves.
        q_before = client.idle_positions()
        np.testing.assert_array_equal(q_before, joints_of(results[-1], "final"))
        n_cmd = len(client.commands)
        for what, position, quat, frame, words in BAD_GOALS:
            status = client.result(client.send(position, quat, frame))
            check_rejected(status, words)
            assert "arm not moved" in status.message, what
            assert values_of(status)["goal_frame_id"] == frame, what
        client.spin_for(0.3)
        assert len(client.commands) == n_cmd, "a rejected goal moved the arm"
        np.testing.assert_array_equal(client.idle_positions(), q_before)

        # The example client: four waypoints, four results, exit code 0.
        example = subprocess.run(
            [sys.executable, str(EXAMPLE), "--timeout", str(RESULT_TIMEOUT_S),
             "--discovery-timeout", str(DISCOVERY_TIMEOUT_S), "--namespace", ns],
            capture_output=True, text=True, timeout=90)
        assert example.returncode == 0, example.stdout + example.stderr
        for name in ("pre-push A", "push B", "pre-grasp A", "above-basket B"):
            assert name in example.stdout
        assert "4 results" in example.stdout
        assert example.stdout.count(BUDGET_EXHAUSTED) == 4, example.stdout
    finally:
        client.close()
    # SIGTERM (what a process manager sends) ends serve cleanly, and its sim child with it.
    proc.terminate()
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail("serve ignored SIGTERM")
    assert proc.returncode == serve.EXIT_INTERRUPTED, err[-3000:]
    started = re.search(r"started sim_node \(pid (\d+)\)", err)
    assert started, err[-3000:]
    assert not Path(f"/proc/{started.group(1)}").exists(), "the sim child outlived serve"
    assert (tmp_path / "sim_node.log").exists()


@pytest.mark.ros
def test_serve_attached_to_a_running_arm_preempts(run_dir: Path, policy: TrainedPolicy,
                                                  ros_domain: int, node_processes) -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    ns = private_namespace(ros_domain)
    sim = node_processes.start("pccl_sim_bridge.sim_node", "--namespace", ns, "--ros-args",
                               "-p", "mode:=kinematic")
    proc = node_processes.start(
        "pccl_agent.apps.serve", "--checkpoint", str(run_dir), "--arm", "attach",
        "--goal-policy", "preempt", "--max-steps", str(MAX_STEPS), "--epsilon", TINY_EPSILON,
        "--arm-timeout", str(ARM_TIMEOUT_S),
        "--ros-args", "-r", f"__ns:={ns}")  # as serve.launch.py passes the namespace
    client = ServeClient([sim, proc], ns)
    try:
        client.connect()
        task, eps = policy.task, float(TINY_EPSILON)
        goals = far_goals(6, seed=21)

        def after_commands(k: int) -> None:
            n = len(client.commands)
            client.spin_until(lambda: len(client.commands) >= n + k, "the reach's commands",
                              RESULT_TIMEOUT_S)

        # G2 pre-empts G1 mid-reach; G2 then runs its full budget.
        s1 = client.send_goal(goals[0])
        after_commands(3)
        s2 = client.send_goal(goals[1])
        v1 = check_reach_result(client.result(s1), goals[0], task, eps, MAX_STEPS)
        v2 = check_reach_result(client.result(s2), goals[1], task, eps, MAX_STEPS)
        assert v1["outcome"] == PREEMPTED and 2 <= int(v1["steps"]) < MAX_STEPS
        assert v2["outcome"] == BUDGET_EXHAUSTED
        np.testing.assert_array_equal(joints_of(v2, "start"), joints_of(v1, "final"))
        assert client.order.index(s1) < client.order.index(s2)

        # A rejected goal pre-empts nothing.
        s3 = client.send_goal(goals[2])
        after_commands(3)
        check_rejected(client.result(client.send((0.4, -0.3, 0.3), frame="map")), "map")
        v3 = check_reach_result(client.result(s3), goals[2], task, eps, MAX_STEPS)
        assert v3["outcome"] == BUDGET_EXHAUSTED

        # A burst: the last goal wins, every goal gets exactly one result.
        burst = [client.send_goal(g) for g in goals[3:]]
        outcomes = [values_of(client.result(s))["outcome"] for s in burst]
        assert outcomes[:-1] == [PREEMPTED] * (len(burst) - 1)
        check_reach_result(client.results[burst[-1]], goals[-1], task, eps, MAX_STEPS)
        assert outcomes[-1] == BUDGET_EXHAUSTED
        client.spin_for(0.2)
        assert len(client.results) == len(client.order)

        # The arm goes away mid-reach: an ERROR result after --arm-timeout, serve lives on.
        s7 = client.send_goal(goals[0])
        after_commands(3)
        client.procs = [proc]
        node_processes.stop(sim)
        status = client.result(s7, timeout=ARM_TIMEOUT_S + 10)
        v7 = values_of(status)
        assert status.level == DiagnosticStatus.ERROR and v7["outcome"] == "arm_error"
        assert "arm failed" in status.message and "did not answer" in status.message, status
        assert proc.poll() is None
    finally:
        client.close()
    _, err = node_processes.stop(proc)
    assert proc.returncode == serve.EXIT_INTERRUPTED, err[-3000:]


@pytest.mark.ros
def test_serve_without_an_arm_exits_3(run_dir: Path, ros_domain: int, node_processes) -> None:
    proc = node_processes.start(
        "pccl_agent.apps.serve", "--checkpoint", str(run_dir), "--arm", "attach",
        "--discovery-timeout", "1", "--namespace", private_namespace(ros_domain))
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("serve without an arm did not give up")
    assert proc.returncode == serve.EXIT_SILENT, err[-3000:]
    assert "no arm node" in err and "pccl/joint_increment" in err
