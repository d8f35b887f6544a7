"""The layout of tests/: a folder per kind, one naming scheme, and a test file for every
module that has logic of its own.

- Kinds: ``unit/`` (pure logic, no DDS), ``ros/`` (real nodes over DDS), ``e2e/`` (whole
  programs on tiny runs), ``properties/`` (hypothesis). No test file lives anywhere else.
- Names: ``test_<module>.py``, or ``test_<module>_<aspect>.py`` for a second file on one
  module (``test_buffer_persistence.py``). A module is named by its file (a package's
  ``__init__.py`` by its folder), or by its folder and file (``viewer/node.py``:
  ``test_viewer_node.py``; a package folder loses its ``pccl_``). Where two modules share a
  file name only the second form names them (``test_apps_render.py``,
  ``test_sim_bridge_render.py``). A test file counts for the module with the longest name it
  starts with, so ``test_arm_batch.py`` is arm_batch's, not arm's.
- Logic: a module has logic when it defines a function or method whose body does something
  besides a docstring, ``...`` or ``pass``. Pure data (constants, dataclasses without
  methods, exceptions, Protocols) needs no file of its own; the modules that import it test
  it. Such a module gets its own file once it grows a function.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
TESTS = ROOT / "tests"
PACKAGES = ("pccl_msgs_py", "pccl_sim_bridge", "pccl_curriculum", "pccl_agent")
KINDS = ("unit", "ros", "e2e", "properties")
TEST_NAME = re.compile(r"test_[a-z0-9]+(_[a-z0-9]+)*\.py")

EXEMPT: dict[str, str] = {}
"""Modules with logic that need no test file of their own, each with its reason (keep it
empty unless a module truly cannot be tested on its own)."""


def has_logic(tree: ast.Module) -> bool:
    """Whether a module defines a function or method that does something."""
    for node in ast.walk(tree):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            body = body[1:]  # the docstring
        if any(not (isinstance(s, ast.Pass) or (isinstance(s, ast.Expr) and isinstance(
                s.value, ast.Constant) and s.value.value is Ellipsis)) for s in body):
            return True
    return False


def module_names() -> dict[Path, set[str]]:
    """Each module file of the four packages -> the names its test files may carry."""
    files = [p for package in PACKAGES for p in sorted((SRC / package / package).rglob("*.py"))]

    def bare(path: Path) -> str:
        return path.parent.name if path.name == "__init__.py" else path.stem

    def qualified(path: Path) -> str:
        folder = path.parent.parent if path.name == "__init__.py" else path.parent
        return f"{folder.name.removeprefix('pccl_')}_{bare(path)}"

    counts: dict[str, int] = {}
    for path in files:
        counts[bare(path)] = counts.get(bare(path), 0) + 1
    return {p: {qualified(p), *([bare(p)] if counts[bare(p)] == 1 else [])} for p in files}


def all_names(names: dict[Path, set[str]]) -> set[str]:
    return set().union(*names.values())


def owner(test_file: str, names: set[str]) -> str | None:
    """The module name a test file counts for: the longest that names it."""
    stem = test_file.removesuffix(".py").removeprefix("test_")
    matches = [n for n in names if stem == n or stem.startswith(f"{n}_")]
    return max(matches, key=len) if matches else None


def all_test_files() -> list[Path]:
    return sorted(TESTS.rglob("test_*.py"))


def test_every_test_file_is_in_a_kind_folder_and_named_alike() -> None:
    misplaced = [str(p.relative_to(TESTS)) for p in all_test_files()
                 if p.parent.parent != TESTS or p.parent.name not in KINDS]
    assert misplaced == []
    assert [p.name for p in all_test_files() if not TEST_NAME.fullmatch(p.name)] == []
    folders = {p.name for p in TESTS.iterdir() if p.is_dir() and p.name != "__pycache__"
               and not p.name.startswith(".")}
    assert folders == {*KINDS, "data"}


def test_the_owner_rule_on_examples() -> None:
    names = {"arm", "arm_batch", "report", "config", "sim_config", "apps_render"}
    assert owner("test_arm_batch.py", names) == "arm_batch"
    assert owner("test_arm.py", names) == "arm"
    assert owner("test_report_recipes.py", names) == "report"
    assert owner("test_config_errors.py", names) == "config"
    assert owner("test_sim_config.py", names) == "sim_config"
    assert owner("test_render.py", names) is None  # a shared name needs its sub-package
    assert owner("test_armature.py", names) is None  # a name is a whole word


def test_the_logic_rule_on_examples() -> None:
    def logic(source: str) -> bool:
        return has_logic(ast.parse(source))

    assert not logic("X = 1\n'''doc'''\nclass E(ValueError):\n    '''An error.'''\n")
    assert not logic("from typing import Protocol\nclass P(Protocol):\n"
                     "    def step(self) -> int:\n        '''Doc.'''\n        ...\n")
    assert not logic("from dataclasses import dataclass\n@dataclass\nclass D:\n    x: int = 1\n")
    assert logic("def f():\n    return 1\n")
    assert logic("class C:\n    @property\n    def v(self):\n        '''Doc.'''\n"
                 "        return 2\n")


def test_the_module_names_are_unique_and_cover_the_packages() -> None:
    names = module_names()
    claimed = [name for found in names.values() for name in found]
    assert len(claimed) == len(set(claimed))  # no name is two modules'
    by_name = {name: path for path, found in names.items() for name in found}
    assert by_name["apps_render"].parent.name == "apps" and "render" not in by_name
    assert by_name["sim_bridge_render"].parent.name == "pccl_sim_bridge"
    assert by_name["description"].name == "__init__.py"
    assert by_name["reacher"] == by_name["serving_reacher"]
    assert len(names) > 60


def _owned(names: dict[Path, set[str]]) -> set[str | None]:
    return {owner(p.name, all_names(names)) for p in all_test_files()}


def test_every_module_with_logic_has_a_test_file_of_its_name() -> None:
    names = module_names()
    owned = _owned(names)
    missing = sorted(str(path.relative_to(SRC)) for path, found in names.items()
                     if not found & owned and not found & set(EXEMPT)
                     and has_logic(ast.parse(path.read_text(), str(path))))
    assert missing == [], ("modules with logic and no tests/<kind>/test_<module>.py "
                           "(see this file's docstring for the name):\n" + "\n".join(missing))


def test_each_exemption_is_a_module_with_logic_and_no_test_file() -> None:
    names = module_names()
    owned = _owned(names)
    logic = {name for path, found in names.items() for name in found
             if has_logic(ast.parse(path.read_text()))}
    assert {name for name in EXEMPT if name in owned or name not in logic} == set()
