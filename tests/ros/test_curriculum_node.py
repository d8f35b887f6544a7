"""The real curriculum node over DDS: epochs in, latched epsilon out, bad parameters refused.

Each test runs ``python -m pccl_curriculum.curriculum_node`` as a subprocess on its own
ROS domain (the ``ros_domain`` fixture) and talks to it from an rclpy client with its own
Context. Every wait is bounded; the ``node_processes`` fixture always ends the processes.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64, Float64MultiArray, Int64

from pccl_curriculum.schedules import ScheduleConfig, epsilon_at
from pccl_msgs_py.contract import (
    CURRICULUM_LAYOUT_LABEL,
    CURRICULUM_TOPIC,
    EPOCH_TOPIC,
    EPSILON_TOPIC,
    TRAIN_SUCCESS_TOPIC,
)
from pccl_msgs_py.qos import LATCHED_QOS

pytestmark = pytest.mark.ros

MODULE = "pccl_curriculum.curriculum_node"
PARAMS_FILE = Path(__file__).parents[2] / "src/pccl_curriculum/config/curriculum.yaml"
LOG_ENV = {"RCUTILS_LOGGING_USE_STDOUT": "0", "RCUTILS_COLORIZED_OUTPUT": "0"}
TIMEOUT_S = 15.0
"""Bound of every wait; discovery on loopback takes ~1.5 s, a reply milliseconds."""

# A short, steep schedule whose values differ from the defaults at every epoch below 10.
CONFIG = ScheduleConfig(kind="power", e0=0.25, em=0.05, decay_epochs=10, alpha=0.5)
CONFIG_ARGS = [
    "--ros-args",
    *("-p", f"kind:={CONFIG.kind}", "-p", f"e0:={CONFIG.e0!r}", "-p", f"em:={CONFIG.em!r}"),
    *("-p", f"decay_epochs:={CONFIG.decay_epochs}", "-p", f"alpha:={CONFIG.alpha!r}"),
]


class Client:
    """The agent's side of the curriculum topics, in its own rclpy Context."""

    def __init__(self) -> None:
        """Init rclpy (after ``ros_domain`` set the environment) and open the topics."""
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("curriculum_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.epoch_pub = self.node.create_publisher(Int64, EPOCH_TOPIC, LATCHED_QOS)
        self.epsilons: list[float] = []
        self.pairs: list[Float64MultiArray] = []
        self.node.create_subscription(
            Float64, EPSILON_TOPIC, lambda m: self.epsilons.append(m.data), LATCHED_QOS
        )
        self.node.create_subscription(
            Float64MultiArray, CURRICULUM_TOPIC, self.pairs.append, LATCHED_QOS
        )

    def spin_until(self, cond: Callable[[], bool], what: str, proc=None,
                   timeout: float = TIMEOUT_S) -> None:
        """Spin until ``cond()``; fail with ``what`` at the deadline or if ``proc`` exits."""
        deadline = time.monotonic() + timeout
        while not cond():
            if proc is not None and proc.poll() is not None:
                _, err = proc.communicate(timeout=5)
                pytest.fail(f"node exited (rc {proc.returncode}) before {what}:\n{err}")
            if time.monotonic() > deadline:
                pytest.fail(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        """Spin for a fixed time (to show that nothing arrives)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_curriculum_node(self, proc) -> None:
        """Wait until the node's publishers and subscriber have matched ours."""
        self.spin_until(
            lambda: self.epoch_pub.get_subscription_count() >= 1
            and self.node.count_publishers(EPSILON_TOPIC) >= 1
            and self.node.count_publishers(CURRICULUM_TOPIC) >= 1,
            "the curriculum node to match",
            proc,
        )

    def announce(self, epoch: int, proc, expected: float) -> None:
        """Publish ``epoch`` and wait for one new pair and one new epsilon, then check them."""
        n_pairs, n_eps = len(self.pairs), len(self.epsilons)
        self.epoch_pub.publish(Int64(data=epoch))
        self.spin_until(
            lambda: len(self.pairs) > n_pairs and len(self.epsilons) > n_eps,
            f"epsilon for epoch {epoch}",
            proc,
        )
        assert list(self.pairs[-1].data) == [float(epoch), expected]
        assert self.epsilons[-1] == expected
        assert (len(self.pairs), len(self.epsilons)) == (n_pairs + 1, n_eps + 1)

    def close(self) -> None:
        """Tear down in reverse order; safe after a failed test."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def client(ros_domain: int) -> Iterator[Client]:
    """An rclpy client on the test's own domain, shut down afterwards."""
    c = Client()
    try:
        yield c
    finally:
        c.close()


def test_publishes_epsilon_per_epoch_latched(client: Client, node_processes) -> None:
    proc = node_processes.start(MODULE, *CONFIG_ARGS, env=LOG_ENV)
    client.wait_for_curriculum_node(proc)
    client.spin_for(0.3)
    assert client.pairs == [] and client.epsilons == [], "nothing before the first epoch"

    for epoch in (0, 5, 9, 10, 11, 3):
        client.announce(epoch, proc, epsilon_at(CONFIG, epoch))
    assert client.pairs[0].data[1] == CONFIG.e0 and client.pairs[3].data[1] == CONFIG.em
    dim = client.pairs[-1].layout.dim
    assert [(d.label, d.size, d.stride) for d in dim] == [(CURRICULUM_LAYOUT_LABEL, 2, 2)]

    n_pairs = len(client.pairs)
    client.epoch_pub.publish(Int64(data=-3))  # refused: nothing may come back
    client.spin_for(0.5)
    assert len(client.pairs) == n_pairs

    client.announce(7, proc, epsilon_at(CONFIG, 7))
    client.announce(7, proc, epsilon_at(CONFIG, 7))  # a repeat is re-published, unchanged

    late_eps: list[float] = []
    late_pairs: list[Float64MultiArray] = []
    client.node.create_subscription(Float64, EPSILON_TOPIC, lambda m: late_eps.append(m.data),
                                    LATCHED_QOS)
    client.node.create_subscription(Float64MultiArray, CURRICULUM_TOPIC, late_pairs.append,
                                    LATCHED_QOS)
    client.spin_until(lambda: late_eps and late_pairs, "the latched value (late subscriber)",
                      proc)
    assert late_eps == [epsilon_at(CONFIG, 7)]
    assert [list(p.data) for p in late_pairs] == [[7.0, epsilon_at(CONFIG, 7)]]

    _, err = node_processes.stop(proc)
    assert proc.returncode == 0, err
    assert "ignoring negative epoch -3" in err


@pytest.mark.parametrize(
    ("override", "name"),
    [
        ("e0:=-1.0", "e0"),
        ("e0:=fast", "e0"),  # a string where a number is declared
        ("em:=0.5", "em"),  # above e0
        ("kind:=cubic", "kind"),
        ("decay_epochs:=0", "decay_epochs"),
        ("alpha:=0.0", "alpha"),
    ],
)
def test_invalid_parameter_refuses_to_start(ros_domain: int, node_processes,
                                            override: str, name: str) -> None:
    proc = node_processes.start(MODULE, "--ros-args", "-p", override, env=LOG_ENV)
    _, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 2, err
    (line,) = [x for x in err.splitlines() if "refusing to start" in x]
    assert re.search(rf"\b{name}\b", line), line


def test_help_lists_every_parameter(node_processes) -> None:
    proc = node_processes.start(MODULE, "--help")
    out, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 0, err
    for name in ("kind", "e0", "em", "decay_epochs", "alpha", "steps", EPSILON_TOPIC):
        assert name in out
    proc = node_processes.start(MODULE, "e0:=0.2")  # forgot --ros-args -p
    _, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 2 and "--ros-args" in err


def test_restarted_node_republishes_for_the_latched_epoch(client: Client,
                                                          node_processes) -> None:
    first = node_processes.start(MODULE, *CONFIG_ARGS, env=LOG_ENV)
    client.wait_for_curriculum_node(first)
    client.announce(4, first, epsilon_at(CONFIG, 4))
    _, err = node_processes.stop(first)  # SIGINT, as a supervisor or Ctrl-C would
    assert first.returncode == 0, err

    client.pairs.clear()
    client.epsilons.clear()
    # The replacement runs the shipped defaults, so its value tells it apart from the first.
    second = node_processes.start(MODULE, "--ros-args", "--params-file", str(PARAMS_FILE),
                                  env=LOG_ENV)
    expected = epsilon_at(ScheduleConfig(), 4)
    assert expected != epsilon_at(CONFIG, 4)
    client.spin_until(lambda: client.pairs and client.epsilons,
                      "the restarted node's epsilon (no new epoch sent)", second)
    assert [list(p.data) for p in client.pairs] == [[4.0, expected]]
    assert client.epsilons == [expected]


ADAPTIVE = ScheduleConfig(kind="adaptive", e0=0.2, em=0.05, adaptive_target=0.5,
                          adaptive_window=2, adaptive_factor=0.5)
ADAPTIVE_ARGS = ["--ros-args", "-p", "kind:=adaptive", "-p", "e0:=0.2", "-p", "em:=0.05",
                 "-p", "adaptive_target:=0.5", "-p", "adaptive_window:=2",
                 "-p", "adaptive_factor:=0.5"]


def test_adaptive_node_answers_from_the_latched_success_history(client: Client,
                                                                node_processes) -> None:
    success_pub = client.node.create_publisher(Float64MultiArray, TRAIN_SUCCESS_TOPIC,
                                               LATCHED_QOS)
    proc = node_processes.start(MODULE, *ADAPTIVE_ARGS, env=LOG_ENV)
    client.wait_for_curriculum_node(proc)
    client.spin_until(lambda: success_pub.get_subscription_count() >= 1,
                      "the node to subscribe the success history", proc)
    client.announce(0, proc, 0.2)  # epoch 0 needs no history
    history = [0.9, 0.8]  # a good window of 2 -> epoch 2 trains at 0.1
    success_pub.publish(Float64MultiArray(data=history))
    client.spin_for(0.3)
    client.announce(2, proc, epsilon_at(ADAPTIVE, 2, history))
    assert client.epsilons[-1] == 0.1

    # Epoch first, history later: the node waits for the history, then answers.
    n_pairs = len(client.pairs)
    client.epoch_pub.publish(Int64(data=4))
    client.spin_for(0.5)
    assert len(client.pairs) == n_pairs, "answered epoch 4 without its history"
    history += [1.0, 1.0]
    success_pub.publish(Float64MultiArray(data=history))
    client.spin_until(lambda: len(client.pairs) > n_pairs, "the deferred epsilon", proc)
    assert list(client.pairs[-1].data) == [4.0, epsilon_at(ADAPTIVE, 4, history)] == [4.0, 0.05]

    success_pub.publish(Float64MultiArray(data=[2.0]))  # not a success rate: ignored
    client.spin_for(0.3)
    client.announce(4, proc, 0.05)  # still answered from the good history
    success_pub.publish(Float64MultiArray(data=history))  # the latched value is the last one

    # A restarted node rebuilds the same value from the two latched topics alone.
    node_processes.stop(proc)
    client.pairs.clear()
    second = node_processes.start(MODULE, *ADAPTIVE_ARGS, env=LOG_ENV)
    client.spin_until(lambda: client.pairs, "the restarted adaptive node's epsilon", second)
    assert [list(p.data) for p in client.pairs] == [[4.0, 0.05]]
    _, err = node_processes.stop(second)
    assert second.returncode == 0, err
