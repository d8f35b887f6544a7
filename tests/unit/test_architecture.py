"""The house rules of docs/architecture.md, read from the source's own imports.

Every ``import`` and ``from ... import`` anywhere in a module counts (function-level and
TYPE_CHECKING ones too): a lazy import still ties two modules together.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"
PACKAGES = ("pccl_msgs_py", "pccl_sim_bridge", "pccl_curriculum", "pccl_agent")

LAYERS: tuple[tuple[str, ...], ...] = (
    ("pccl_msgs_py",),
    ("pccl_sim_bridge", "pccl_curriculum"),
    ("pccl_agent.task",),
    ("pccl_agent.algos",),
    ("pccl_agent.replay",),
    ("pccl_agent.config",),
    ("pccl_agent.transports",),
    ("pccl_agent.training",),
    ("pccl_agent.serving", "pccl_agent.envs"),
    ("pccl_agent.apps",),
    ("pccl_agent.research",),
)
"""Lowest first: a part may import only parts of lower layers (and itself)."""

SIMULATOR_MODULES = ("pccl_sim_bridge.simulator", "pccl_sim_bridge.sim_config",
                     "pccl_sim_bridge.inproc_arm", "pccl_sim_bridge.render",
                     "pccl_sim_bridge.sim_node")
AGENT_SIMULATOR_DOOR = {"pccl_agent.transports.inprocess"}
"""The only agent module that may name the simulator (MuJoCo behind the ``Arm`` interface)."""


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for the four packages' importable modules."""
    modules = {}
    for package in PACKAGES:
        for path in (SRC / package / package).rglob("*.py"):
            parts = list(path.relative_to(SRC / package).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (a name resolves to its longest module)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            else:
                continue
            for imported in names:
                while imported and imported not in modules:
                    imported = imported.rpartition(".")[0]
                if imported and imported != name:
                    targets.add(imported)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def part_of(module: str) -> str:
    """The layer part a module belongs to: an agent sub-package, or a whole package."""
    parts = module.split(".")
    if parts[0] == "pccl_agent" and len(parts) > 1:
        return ".".join(parts[:2])
    return parts[0]


GRAPH = import_graph(module_files())


def test_the_graph_reader_sees_real_imports() -> None:
    assert "pccl_agent.algos.factory" in GRAPH["pccl_agent.training.trainer"]
    assert "pccl_msgs_py.contract" in GRAPH["pccl_sim_bridge.kinematics"]
    assert len(GRAPH) > 60


def test_the_cycle_finder_finds_a_planted_cycle() -> None:
    planted = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(planted) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles() -> None:
    assert cycles(GRAPH) == []


def test_every_part_imports_only_lower_layers() -> None:
    rank = {part: i for i, layer in enumerate(LAYERS) for part in layer}
    wrong = []
    for module, targets in GRAPH.items():
        here = part_of(module)
        assert here in rank or module == "pccl_agent", f"{module} is in no layer"
        for target in targets:
            there = part_of(target)
            if there != here and rank.get(there, -1) >= rank.get(here, -1):
                wrong.append(f"{module} -> {target}")
    assert wrong == []


def test_no_runtime_module_imports_research() -> None:
    users = {m for m, targets in GRAPH.items()
             if not m.startswith("pccl_agent.research")
             and any(t.startswith("pccl_agent.research") for t in targets)}
    assert users == set()


def test_the_agent_names_the_simulator_in_one_module_only() -> None:
    naming = {m for m, targets in GRAPH.items() if m.startswith("pccl_agent")
              and any(t in SIMULATOR_MODULES for t in targets)}
    assert naming == AGENT_SIMULATOR_DOOR


def test_no_agent_module_imports_mujoco() -> None:
    offenders = []
    for module, path in module_files().items():
        if not module.startswith("pccl_agent"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [module for n in names if n.split(".")[0] == "mujoco"]
    assert offenders == []


def test_no_module_over_600_lines() -> None:
    long = {m: n for m, p in module_files().items()
            if (n := len(p.read_text().splitlines())) > 600}
    assert long == {}


def test_only_the_research_tooling_imports_ray() -> None:
    """Ray (and Tune, Optuna) serve the grids and searches; a runtime module that needed
    them would make every install of the stack carry a cluster framework."""
    users = set()
    for module, path in module_files().items():
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] in ("ray", "optuna") for n in names):
                users.add(module)
    assert users and all(m.startswith("pccl_agent.research.") for m in users), users
