"""One exit-code table for every command, so a script can act on a status from any of them.

Each code is a module constant whose docstring is its meaning; :func:`markdown_table` renders
those docstrings as the table in ``docs/exit-codes.md`` (a test checks the two agree), so the
docstring here is the one place a code is defined. The first line of a docstring is the
meaning; a line ``Commands: ...`` names who returns it.

Pure Python: no ROS import, so the ROS-free cores and the command lines can use it.
"""

from __future__ import annotations

import ast
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Final

EXIT_OK: Final[int] = 0
"""Done: the command did what it was asked (a node stopped by a signal also ends with 0).

Commands: every command and node.
"""

EXIT_FAILED: Final[int] = 1
"""The job ran but its outcome is a failure: a run of the grid failed, or records differ.

Commands: experiments, run_records --verify.
"""

EXIT_USAGE: Final[int] = 2
"""Bad input: a usage error, a malformed config, value or parameter, or an unreadable file.

Commands: every command and node; nothing was started or written.
"""

EXIT_UNAVAILABLE: Final[int] = 3
"""Something the command needs outside itself did not answer or is missing.

Commands: train and serve (the arm or the curriculum went silent or never appeared),
render (no OpenGL context could be made), experiments and experiments tune (no Ray cluster
answers at --address).
"""

EXIT_NODE_DIED: Final[int] = 4
"""A child node (the sim or curriculum node started by the command) died and stayed down.

Commands: train, serve (the message names the node and shows the tail of its log).
"""

EXIT_INTERRUPTED: Final[int] = 130
"""Interrupted by SIGINT (Ctrl-C) or SIGTERM; what was saved so far is kept.

Commands: train, evaluate, serve, render, viewer, experiments, run_records --verify (128 +
SIGINT, as a shell reports it).
"""


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Make SIGTERM raise KeyboardInterrupt inside the block, so a ``kill`` ends a command the
    way Ctrl-C does (cleanup runs, exit ``EXIT_INTERRUPTED``) instead of killing it outright.

    Off the main thread (where Python cannot set handlers) the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@dataclass(frozen=True)
class ExitCode:
    """One row of the table, read from a constant and its docstring."""

    code: int
    name: str
    meaning: str
    commands: str


@cache
def table() -> tuple[ExitCode, ...]:
    """Read the ``EXIT_*`` constants and their docstrings, so the table has one source.

    Returns:
        The rows in the order they are defined here.
    """
    tree = ast.parse(Path(__file__).read_text(encoding="utf-8"))
    rows = []
    for stmt, after in zip(tree.body, tree.body[1:], strict=False):
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
                and stmt.target.id.startswith("EXIT_")):
            continue
        if not (isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)):
            raise AssertionError(f"{stmt.target.id} has no docstring")
        text = " ".join(after.value.value.split())
        meaning, _, commands = text.partition(" Commands: ")
        rows.append(ExitCode(globals()[stmt.target.id], stmt.target.id, meaning,
                             commands.rstrip(".")))
    return tuple(rows)


def markdown_table() -> str:
    """Render the table as markdown, the text ``docs/exit-codes.md`` must hold.

    Returns:
        A markdown table with a header row, one row per code, and a final newline.
    """
    lines = ["| Code | Name | Meaning | Returned by |", "| ---: | --- | --- | --- |"]
    lines += [f"| {row.code} | `{row.name}` | {row.meaning} | {row.commands} |"
              for row in table()]
    return "\n".join(lines) + "\n"


__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_NODE_DIED",
    "EXIT_OK",
    "EXIT_UNAVAILABLE",
    "EXIT_USAGE",
    "ExitCode",
    "markdown_table",
    "sigterm_as_interrupt",
    "table",
]
