"""NodeGraph and the arguments it gives its children: the run's settings reach the nodes,
every child gets its log in the run folder, a dead child is named (and restarted within
the budget), and stop ends even a child that ignores SIGINT and SIGTERM.

The children here are stdlib modules run with ``python -m`` (no ROS): what NodeGraph does
with processes does not depend on what they are.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import pytest

from pccl_agent.config import ExperimentConfig
from pccl_agent.transports.graph import NodeGraph, curriculum_node_args, sim_node_args

SLEEP = ("timeit", ["-n", "1", "-r", "1", "import time; time.sleep(60)"])
"""A child that runs until it is stopped (SIGINT ends it with KeyboardInterrupt)."""
STUBBORN = ("timeit", ["-n", "1", "-r", "1", "-s",
                       "import signal; signal.signal(2, signal.SIG_IGN); "
                       "signal.signal(15, signal.SIG_IGN); print('ready', flush=True)",
                       "import time; time.sleep(60)"])
"""A child that ignores SIGINT and SIGTERM (as a stuck rclpy process can)."""
FAILS = ("json.tool", ["/no/such/file.json"])
"""A child that exits at once with code 2 (argparse) and a message."""


def _params(args: list[str]) -> dict[str, str]:
    return dict(a.split(":=", 1) for a, flag in zip(args[1:], args, strict=False)
                if flag == "-p")


def test_sim_node_gets_the_runs_mode_seed_and_idle_rate() -> None:
    config = ExperimentConfig()
    config.train.arm_mode = "dynamic"
    args = sim_node_args(config, sim_seed=1234, idle_publish_hz=2)
    assert args[0] == "--ros-args"
    assert _params(args) == {"mode": "dynamic", "seed": "1234", "idle_publish_hz": "2.0"}
    assert "-r" not in args  # no namespace: no remap


def test_a_namespace_reaches_both_children_as_a_remap() -> None:
    config = ExperimentConfig()
    config.train.namespace = "arm2"
    for args in (sim_node_args(config, 0), curriculum_node_args(config)):
        assert args[-2:] == ["-r", "__ns:=arm2"]


def test_every_schedule_field_reaches_curriculum_node_in_ros_syntax() -> None:
    config = ExperimentConfig()
    params = _params(curriculum_node_args(config))
    fields = dataclasses.fields(config.curriculum)
    assert list(params) == [f.name for f in fields]
    for f in fields:
        value = getattr(config.curriculum, f.name)
        text = params[f.name]
        if isinstance(value, bool):
            assert text == ("true" if value else "false")  # ROS YAML booleans
        elif isinstance(value, float):
            assert float(text) == value  # repr: no digits lost
        elif isinstance(value, (list, tuple)):
            assert text.startswith("[") and text.endswith("]")
        else:
            assert text == str(value)


def test_a_tuple_parameter_is_a_list_of_floats() -> None:
    from pccl_agent.transports.graph import _param

    assert _param("g", (1, 2.5)) == ["-p", "g:=[1.0,2.5]"]
    assert _param("flag", False) == ["-p", "flag:=false"]
    assert _param("e", 0.1) == ["-p", "e:=0.1"]


def _graph(tmp_path: Path, *specs: tuple[str, tuple[str, list[str]]],
           max_restarts: int = 0) -> NodeGraph:
    return NodeGraph(ExperimentConfig(), tmp_path, sim_seed=0, max_restarts=max_restarts,
                     specs=[(name, module, args) for name, (module, args) in specs])


def test_the_default_graph_is_sim_node_and_curriculum_node(tmp_path: Path) -> None:
    graph = NodeGraph(ExperimentConfig(), tmp_path, sim_seed=7)
    assert [(name, module) for name, module, _ in graph._specs] == [
        ("sim_node", "pccl_sim_bridge.sim_node"),
        ("curriculum_node", "pccl_curriculum.curriculum_node")]
    assert _params(graph._specs[0][2])["seed"] == "7"


def test_a_dead_child_is_named_with_the_tail_of_its_log(tmp_path: Path) -> None:
    graph = _graph(tmp_path, ("alive", SLEEP), ("broken", FAILS))
    graph.start()
    try:
        assert graph.procs[1][1].wait(timeout=30) == 2
        with pytest.raises(RuntimeError, match="broken exited with code 2") as info:
            graph.check_alive()
        assert "No such file" in str(info.value)  # json.tool's own message, from the log
        assert (tmp_path / "alive.log").exists() and (tmp_path / "broken.log").exists()
    finally:
        graph.stop(grace_s=5.0)
    assert all(proc.poll() is not None for _, proc in graph.procs)


def test_a_dead_child_is_restarted_until_the_budget_is_spent(tmp_path: Path) -> None:
    graph = _graph(tmp_path, ("broken", FAILS), max_restarts=2)
    graph.start()
    try:
        for expected in (1, 2):
            graph.procs[0][1].wait(timeout=30)
            first = graph.procs[0][1]
            graph.restart_dead()
            assert graph.restarts == expected and graph.procs[0][1] is not first
        graph.procs[0][1].wait(timeout=30)
        with pytest.raises(RuntimeError, match="broken exited with code 2"):
            graph.restart_dead()
        assert graph.restarts == 2
        # each start appended to the same log
        assert (tmp_path / "broken.log").read_text().count("No such file") == 3
    finally:
        graph.stop(grace_s=5.0)


def test_restart_dead_leaves_live_children_alone(tmp_path: Path) -> None:
    graph = _graph(tmp_path, ("alive", SLEEP), max_restarts=1)
    graph.start()
    try:
        proc = graph.procs[0][1]
        graph.restart_dead()
        assert graph.procs[0][1] is proc and graph.restarts == 0
    finally:
        graph.stop(grace_s=5.0)
    assert proc.returncode is not None


def test_stop_ends_a_child_that_ignores_sigint_and_sigterm(tmp_path: Path) -> None:
    graph = _graph(tmp_path, ("stubborn", STUBBORN), ("polite", SLEEP))
    graph.start()
    deadline = time.monotonic() + 30
    while "ready" not in (tmp_path / "stubborn.log").read_text():
        assert time.monotonic() < deadline, "the stubborn child never started"
        time.sleep(0.05)
    start = time.monotonic()
    graph.stop(grace_s=0.5)
    took = time.monotonic() - start
    stubborn, polite = (proc for _, proc in graph.procs)
    assert stubborn.returncode == -9  # SIGKILL, after SIGINT and SIGTERM were ignored
    assert polite.returncode not in (None, -9)  # ended by SIGINT, not killed
    assert took < 5.0


def test_the_standin_imperfections_reach_sim_node_with_a_longer_period() -> None:
    """Training noise and dead time go to the child as SimConfig parameters, and the control
    period grows by the delay (as in process), so both transports simulate the same arm."""
    from pccl_agent.training.session import sim_config_for

    config = ExperimentConfig()
    config.train.arm_mode = "dynamic"
    config.train.position_noise_std = 0.002
    config.train.actuation_delay_s = 0.05
    params = _params(sim_node_args(config, sim_seed=3))
    inproc = sim_config_for(config)
    assert params["position_noise_std"] == "0.002" and params["actuation_delay_s"] == "0.05"
    assert float(params["control_period"]) == inproc.control_period > 0.05
    assert inproc.position_noise_std == 0.002 and inproc.actuation_delay_s == 0.05
    assert "control_period" not in _params(sim_node_args(ExperimentConfig(), sim_seed=3))
