"""Spinning helpers: every wait bounded, a shutdown ends the spin, and ``run_node`` turns a
startup error into exit 2 and SIGINT into a clean 0, destroying the node either way."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest
import rclpy

from pccl_msgs_py.spinning import make_executor, spin_until, spin_until_shutdown

pytestmark = pytest.mark.ros

TIMEOUT_S = 20.0


def test_make_executor_holds_the_nodes(ros_context) -> None:
    a = rclpy.create_node("spin_a", context=ros_context)
    b = rclpy.create_node("spin_b", context=ros_context)
    executor = make_executor(a, b, context=ros_context)
    assert {n.get_name() for n in executor.get_nodes()} == {"spin_a", "spin_b"}
    executor.shutdown()
    a.destroy_node()
    b.destroy_node()


def test_spin_until_is_bounded_and_says_whether_it_got_there(ros_context) -> None:
    node = rclpy.create_node("spin_until", context=ros_context)
    executor = make_executor(node, context=ros_context)
    start = time.monotonic()
    assert spin_until(executor, lambda: True, timeout_s=5.0)  # already done: no wait
    assert time.monotonic() - start < 0.5
    start = time.monotonic()
    assert not spin_until(executor, lambda: False, timeout_s=0.3)
    assert 0.3 <= time.monotonic() - start < 1.5
    fired: list[int] = []
    node.create_timer(0.05, lambda: fired.append(1))
    assert spin_until(executor, lambda: len(fired) >= 3, timeout_s=TIMEOUT_S)
    assert len(fired) >= 3  # the callbacks ran inside the spin
    executor.shutdown()
    node.destroy_node()


def test_spin_until_shutdown_returns_once_the_context_is_shut_down(ros_context) -> None:
    node = rclpy.create_node("spin_shutdown", context=ros_context)
    executor = make_executor(node, context=ros_context)
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            rclpy.shutdown(context=ros_context)  # what rclpy's SIGINT handler does

    node.create_timer(0.05, tick)
    start = time.monotonic()
    spin_until_shutdown(executor, context=ros_context, poll_s=0.05)
    assert len(ticks) == 3 and time.monotonic() - start < TIMEOUT_S
    assert not rclpy.ok(context=ros_context)


RUN_NODE = textwrap.dedent("""
    import sys
    import rclpy
    from pccl_msgs_py.spinning import run_node

    destroyed = []

    def make(fail=None):
        def build():
            if fail is not None:
                raise fail
            node = rclpy.create_node("run_node_test")
            original = node.destroy_node
            node.destroy_node = lambda: (destroyed.append(1), original())[1]
            return node
        return build

    mode = sys.argv[1]
    if mode == "startup":
        print("rc", run_node("demo", [], make(ValueError("bad parameter x")), (ValueError,)))
        print("ok_after", rclpy.ok())
        def refuse(node, executor):
            raise LookupError("no peer")
        print("rc", run_node("demo", [], make(), (LookupError,), before_spin=refuse))
        print("destroyed", len(destroyed), "ok_after", rclpy.ok())
        try:
            run_node("demo", [], make(RuntimeError("a bug")), (ValueError,))
        except RuntimeError as exc:
            print("propagated", exc, "ok_after", rclpy.ok())
    else:
        def ready(node, executor):
            # said from inside the spin: the signal then lands on a spinning node (a SIGINT
            # between building the executor and spinning it is another case: see run_node)
            def once():
                timer.cancel()
                print("spinning", flush=True)
            timer = node.create_timer(0.01, once)
        print("rc", run_node("demo", [], make(), (ValueError,), before_spin=ready))
        print("destroyed", len(destroyed), "ok_after", rclpy.ok(), flush=True)
""")


def test_run_node_refuses_startup_errors_with_exit_2(ros_domain: int) -> None:
    proc = subprocess.run([sys.executable, "-c", RUN_NODE, "startup"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [
        "rc 2", "ok_after False",
        "rc 2", "destroyed 1 ok_after False",  # the node built before the refusal is gone
        "propagated a bug ok_after False"]  # not a startup error: raised, still cleaned up
    assert "demo: bad parameter x" in proc.stderr and "demo: no peer" in proc.stderr


def test_run_node_ends_cleanly_on_sigint(ros_domain: int) -> None:
    proc = subprocess.Popen([sys.executable, "-c", RUN_NODE, "spin"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "spinning"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
    assert proc.returncode == 0, err
    assert out.splitlines() == ["rc 0", "destroyed 1 ok_after False"]
