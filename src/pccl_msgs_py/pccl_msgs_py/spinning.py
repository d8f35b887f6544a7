"""Spinning that ends on SIGINT/SIGTERM and stays fast.

``EventsExecutor`` gives ~3-4x the lockstep rate of the default executor here, but its
``spin()`` neither returns nor raises on SIGINT (measured: it busy-loops at ~95% CPU after
the context is shut down). ``spin_once`` in a loop guarded by ``rclpy.ok`` does both.
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


def make_executor(*nodes: Node, context: Context | None = None) -> EventsExecutor:
    """An EventsExecutor holding ``nodes`` (use it from one thread only: see GOTCHAS)."""
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def spin_until_shutdown(executor: EventsExecutor, context: Context | None = None,
                        poll_s: float = 0.1) -> None:
    """Spin until the context shuts down (rclpy's SIGINT/SIGTERM handlers do that), then
    return: a shutdown during a spin (``ExternalShutdownException``) ends it the same way."""
    while rclpy.ok(context=context):
        try:
            executor.spin_once(timeout_sec=poll_s)
        except ExternalShutdownException:
            return


def spin_until(executor: EventsExecutor, done: Callable[[], bool], timeout_s: float,
               poll_s: float = 0.01) -> bool:
    """Spin until ``done()`` or ``timeout_s`` elapses; returns ``done()``. Never unbounded."""
    import time

    deadline = time.monotonic() + timeout_s
    while not done():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        executor.spin_once(timeout_sec=min(poll_s, remaining))
    return True


def run_node(name: str, ros_args: list[str], make_node: Callable[[], Node],
             startup_errors: tuple[type[Exception], ...],
             before_spin: Callable[[Node, EventsExecutor], None] | None = None) -> int:
    """The Jazzy node ``main``: init, build, spin until SIGINT/SIGTERM, always clean up.

    Returns 2 (after printing the reason) when building the node or ``before_spin`` raises
    one of ``startup_errors`` (an invalid parameter, a missing peer), else 0.
    """
    import sys

    rclpy.init(args=[name, *ros_args])
    node = None
    try:
        node = make_node()
        executor = make_executor(node)
        if before_spin is not None:
            before_spin(node, executor)
        spin_until_shutdown(executor)
    except startup_errors as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
