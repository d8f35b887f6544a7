"""CPU placement for the ROS transport (``train.pin_cpus``): the lockstep on two cores.

Over DDS a training step is a ping-pong between the agent and sim_node, so one of them is
always waiting; left to the scheduler, the two processes and their DDS threads may wander
between the cores and run each step's Python work on a cold one. With sim_node (and
curriculum_node) on one CPU and the agent's rollouts on the other, one 150-epoch A/B pair on
this 2-vCPU VM was 31 % faster, three later interleaved pairs showed no difference
(docs/benchmarks.md, the protocol section): an option, off by default. The updates run on
every allowed CPU again, so torch keeps its threads.

Linux only (``os.sched_setaffinity``); with fewer than two allowed CPUs nothing is pinned.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator


def lockstep_cpus() -> tuple[set[int], set[int]] | None:
    """(agent CPUs, node CPUs) for pinning: the first and the last CPU this process may
    use, or None where pinning is impossible (not Linux, or fewer than two CPUs)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2:
        return None
    return {allowed[0]}, {allowed[-1]}


@contextlib.contextmanager
def thread_affinity(cpus: set[int] | None) -> Iterator[None]:
    """Run the calling thread (and what it starts: threads, child processes) on ``cpus``;
    the previous mask is restored on exit. None = leave the placement alone."""
    if cpus is None:
        yield
        return
    previous = os.sched_getaffinity(0)
    os.sched_setaffinity(0, cpus)
    try:
        yield
    finally:
        os.sched_setaffinity(0, previous)
