"""CPU placement for the ROS transport (train.pin_cpus): masks set, inherited, restored."""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

import pytest

from pccl_agent.config import ExperimentConfig
from pccl_agent.transports.affinity import lockstep_cpus, thread_affinity
from pccl_agent.transports.graph import NodeGraph

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"),
                                reason="CPU affinity is Linux-only")


def test_the_split_is_two_disjoint_allowed_cpus_or_nothing() -> None:
    allowed = os.sched_getaffinity(0)
    split = lockstep_cpus()
    if len(allowed) < 2:
        assert split is None
        return
    agent, nodes = split
    assert agent | nodes <= allowed and not agent & nodes
    assert len(agent) == len(nodes) == 1


def test_the_mask_holds_inside_and_is_restored_after_even_on_error() -> None:
    before = os.sched_getaffinity(0)
    one = {min(before)}
    with pytest.raises(RuntimeError), thread_affinity(one):
        assert os.sched_getaffinity(0) == one
        seen = []
        worker = threading.Thread(target=lambda: seen.append(os.sched_getaffinity(0)))
        worker.start()
        worker.join()
        assert seen == [one]  # threads started inside inherit it (torch's, DDS's)
        raise RuntimeError("leave the block by an exception")
    assert os.sched_getaffinity(0) == before
    with thread_affinity(None):
        assert os.sched_getaffinity(0) == before


def test_graph_children_start_on_the_given_cpus(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "affinity_probe.py").write_text(
        "import os, threading\n"
        "masks = []\n"
        "t = threading.Thread(target=lambda: masks.append(os.sched_getaffinity(0)))\n"
        "t.start(); t.join()\n"
        "print('main', sorted(os.sched_getaffinity(0)), 'thread', sorted(masks[0]))\n")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), *sys.path]))
    cpu = max(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    graph = NodeGraph(ExperimentConfig(), tmp_path, sim_seed=0,
                      specs=[("probe", "affinity_probe", [])], cpus={cpu})
    graph.start()
    try:
        assert graph.procs[0][1].wait(timeout=60) == 0
    finally:
        graph.stop()
    assert (tmp_path / "probe.log").read_text().split() == ["main", f"[{cpu}]", "thread",
                                                            f"[{cpu}]"]
    assert os.sched_getaffinity(0) == before  # the parent is not left pinned
