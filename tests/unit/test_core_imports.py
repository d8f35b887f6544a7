"""Core is ROS-free, and the agent side is MuJoCo-free: proven by importing with them blocked.

Each check runs in a fresh interpreter (``sys.executable -c``) whose ``sys.meta_path`` starts
with a finder that refuses the blocked packages. The finder also records every attempt, so a
``try: import rclpy / except ImportError`` inside a core module is caught as well.

Every module of the four packages is classified below; a new module fails
``test_every_module_is_classified`` until someone puts it in one of the lists.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).parents[2] / "src"
PACKAGES = ("pccl_msgs_py", "pccl_sim_bridge", "pccl_curriculum", "pccl_agent")

ROS_PACKAGES = (
    "rclpy", "rcl_interfaces", "rosidl_runtime_py", "rosidl_parser", "rpyutils",
    "builtin_interfaces", "std_msgs", "std_srvs", "sensor_msgs", "geometry_msgs",
    "diagnostic_msgs", "trajectory_msgs", "action_msgs", "unique_identifier_msgs",
    "rosgraph_msgs", "ament_index_python",
)
"""Blocked for the ROS-free cores: rclpy and every ROS message/runtime package."""

MUJOCO_FREE_MODULES = (
    "pccl_msgs_py",
    "pccl_msgs_py.contract",
    "pccl_msgs_py.arm",
    "pccl_msgs_py.wire",  # rclpy only inside its fallback, imported late
    "pccl_msgs_py.exit_codes",
    "pccl_sim_bridge",
    "pccl_sim_bridge.description",
    "pccl_sim_bridge.kinematics",
    "pccl_agent.task.goals",
    "pccl_sim_bridge.ur_bridge_core",
    "pccl_sim_bridge.contract_server",
    "pccl_curriculum",
    "pccl_curriculum.schedules",
    "pccl_agent",
    "pccl_agent.algos.ddpg",
    "pccl_agent.algos.networks",
    "pccl_agent.algos.normalizer",
    "pccl_agent.replay.buffer",
    "pccl_agent.task.rotations",
    "pccl_agent.task.reach",
    "pccl_agent.config",
    "pccl_agent.training.checkpoint",
    "pccl_agent.training.run_lock",
    "pccl_agent.training.trainer",
    "pccl_agent.replay.her",
    "pccl_agent.algos.td3",
    "pccl_agent.algos.sac",
    "pccl_agent.training.rollout",
    "pccl_agent.training.policy",
    "pccl_agent.task.validation",
    "pccl_agent.serving.reacher",
    "pccl_agent.research.experiments",
    "pccl_agent.research.report",
    "pccl_agent.research.run_stats",
    "pccl_agent.research.recipes",
    "pccl_agent.research.run_records",
    "pccl_agent.research.dls_baseline",
    "pccl_agent.research.grasp_eval",
    "pccl_agent.research.sb3_peer",
    "pccl_agent.research.ray_options",
    "pccl_agent.research.search_report",
    "pccl_agent.research.ray_backend",  # Ray, not MuJoCo or ROS: runs go to the workers
    "pccl_agent.research.tune",
    "pccl_agent.training.machine",
    "pccl_agent.transports.affinity",
    "pccl_agent.transports.inprocess",  # the door to the simulator: MuJoCo loads on first use
    "pccl_agent.transports",
    "pccl_agent.task",
    "pccl_agent.task.wrist",
    "pccl_agent.algos",
    "pccl_agent.algos.factory",
    "pccl_agent.replay",
    "pccl_agent.training",
    "pccl_agent.serving",
    "pccl_agent.serving.goal_queue",
    "pccl_agent.serving.shipped",
    "pccl_agent.envs",
    "pccl_agent.apps",
    "pccl_agent.research",
    "pccl_agent.research.figures",
    "pccl_agent.research.grids",
    "pccl_agent.research.prose",
    "pccl_agent.research.scheduler",
    "pccl_agent.research.statistics",
    "pccl_msgs_py.coercion",
    "pccl_sim_bridge.sim_config",
    "pccl_sim_bridge.clamping",
    "pccl_sim_bridge.arm_batch",  # MuJoCo only for the dynamic mode, imported late
    "pccl_sim_bridge.analytic_ik",
    "pccl_sim_bridge.jacobian",
    "pccl_agent.training.batch_rollout",
    "pccl_agent.training.recording",
    "pccl_msgs_py.bags",
    "pccl_sim_bridge.viewer",
    "pccl_sim_bridge.viewer.scene",
    "pccl_sim_bridge.viewer.display",
    "pccl_sim_bridge.viewer.playback",
)
"""Import without MuJoCo (and without ROS): kinematics, goals, schedules and the learner."""

SIMULATOR_MODULES = (
    "pccl_sim_bridge.simulator",
    "pccl_sim_bridge.dynamic_arms",
    "pccl_sim_bridge.inproc_arm",
    "pccl_sim_bridge.render",
    "pccl_agent.envs.gym_env",
    "pccl_agent.apps.render",
)
"""Need MuJoCo (the in-process simulator), but not ROS."""

ROS_FREE_CORES = MUJOCO_FREE_MODULES + SIMULATOR_MODULES

ROS_ADAPTERS = (
    "pccl_msgs_py.conversions",
    "pccl_msgs_py.qos",
    "pccl_msgs_py.spinning",
    "pccl_msgs_py.params",
    "pccl_sim_bridge.sim_node",
    "pccl_sim_bridge.ur_bridge_node",
    "pccl_sim_bridge.contract_server_node",
    "pccl_curriculum.curriculum_node",
    "pccl_agent.transports.ros",
    "pccl_agent.transports.lockstep",
    "pccl_sim_bridge.viewer.node",
)
"""Thin layers over rclpy: allowed (and expected) to import ROS."""

WIRING_MODULES = (
    "pccl_agent.apps.evaluate",
    "pccl_agent.transports.graph",
    "pccl_agent.training.session",
    "pccl_agent.apps.train",
    "pccl_agent.apps.serve",
    "pccl_sim_bridge.viewer.app",
)
"""Entry points that wire cores and adapters together: not checked here."""

_PROBE = r"""
import importlib, importlib.abc, json, sys, traceback

blocked_roots = set(json.loads(sys.argv[1]))
modules = json.loads(sys.argv[2])
attempts = []

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked_roots:
            attempts.append(name)
            raise ImportError(f"{name} is blocked in this test")
        return None

already = sorted(m for m in sys.modules if m.split(".")[0] in blocked_roots)
sys.meta_path.insert(0, Block())
results = {}
for module in modules:
    before = len(attempts)
    try:
        importlib.import_module(module)
        error = None
    except BaseException:
        error = traceback.format_exc(limit=20)
    results[module] = {"error": error, "attempts": sorted(set(attempts[before:]))}
leaked = sorted(m for m in sys.modules if m.split(".")[0] in blocked_roots)
print(json.dumps({"already": already, "results": results, "leaked": leaked}))
"""


def probe(blocked: tuple[str, ...], modules: tuple[str, ...]) -> dict:
    """Import ``modules`` in a fresh interpreter with ``blocked`` packages refused."""
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(list(blocked)), json.dumps(list(modules))],
        capture_output=True, text=True, timeout=240, check=False,
    )
    assert proc.returncode == 0, f"probe crashed (rc {proc.returncode}):\n{proc.stderr}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def assert_clean(report: dict, blocked_what: str) -> None:
    assert report["already"] == [], f"{blocked_what} loaded at interpreter start"
    problems = []
    for module, result in report["results"].items():
        if result["error"] or result["attempts"]:
            problems.append(f"--- {module}: tried to import {result['attempts']}\n"
                            f"{result['error'] or '(import succeeded: ImportError swallowed)'}")
    assert not problems, f"modules that need {blocked_what}:\n" + "\n".join(problems)
    assert report["leaked"] == []


def test_ros_free_cores_import_without_ros() -> None:
    assert_clean(probe(ROS_PACKAGES, ROS_FREE_CORES), "ROS")


def test_kinematics_goals_and_learner_import_without_mujoco() -> None:
    assert_clean(probe((*ROS_PACKAGES, "mujoco"), MUJOCO_FREE_MODULES), "MuJoCo or ROS")


def test_the_probe_catches_a_ros_import() -> None:
    """The blocker itself works: an adapter that needs rclpy is reported."""
    report = probe(ROS_PACKAGES, ("pccl_msgs_py.qos", "pccl_msgs_py.contract"))
    assert report["results"]["pccl_msgs_py.qos"]["error"] is not None
    assert "rclpy" in report["results"]["pccl_msgs_py.qos"]["attempts"]
    assert report["results"]["pccl_msgs_py.contract"]["error"] is None
    report = probe(("mujoco",), ("pccl_sim_bridge.simulator",))
    assert "mujoco" in report["results"]["pccl_sim_bridge.simulator"]["attempts"]


def _modules_on_disk() -> set[str]:
    found = set()
    for package in PACKAGES:
        root = SRC / package / package
        for path in root.rglob("*.py"):
            rel = path.relative_to(root.parent).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            found.add(".".join(parts))
    return found


def test_every_module_is_classified() -> None:
    classified = set(ROS_FREE_CORES) | set(ROS_ADAPTERS) | set(WIRING_MODULES)
    unclassified = sorted(_modules_on_disk() - classified)
    assert not unclassified, (
        f"new modules {unclassified}: add each to ROS_FREE_CORES (and MUJOCO_FREE_MODULES if "
        "it needs no MuJoCo), ROS_ADAPTERS or WIRING_MODULES in tests/unit/test_core_imports.py")
    gone = sorted(classified - _modules_on_disk())
    assert not gone, f"listed modules that no longer exist: {gone}"


def test_lists_do_not_overlap() -> None:
    lists = [ROS_FREE_CORES, ROS_ADAPTERS, WIRING_MODULES]
    flat = [m for lst in lists for m in lst]
    assert len(flat) == len(set(flat))
    assert set(SIMULATOR_MODULES).isdisjoint(MUJOCO_FREE_MODULES)
