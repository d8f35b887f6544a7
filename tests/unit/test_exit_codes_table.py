"""exit_codes: one table, documented once, the same in the docs, and used by every command."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from pccl_msgs_py import exit_codes
from pccl_msgs_py.exit_codes import markdown_table, sigterm_as_interrupt, table

DOCS = Path(__file__).resolve().parents[2] / "docs" / "exit-codes.md"


def test_the_docs_page_holds_the_module_table() -> None:
    assert markdown_table() in DOCS.read_text(encoding="utf-8"), (
        "docs/exit-codes.md differs from pccl_msgs_py.exit_codes; paste markdown_table():\n"
        + markdown_table())


def test_every_constant_is_a_row_with_a_meaning_and_its_commands() -> None:
    constants = {name: value for name, value in vars(exit_codes).items()
                 if name.startswith("EXIT_") and isinstance(value, int)}
    rows = table()
    assert {row.name: row.code for row in rows} == constants
    assert len({row.code for row in rows}) == len(rows), "one meaning per code"
    for row in rows:
        assert row.meaning and row.commands, row
    assert (exit_codes.EXIT_OK, exit_codes.EXIT_USAGE, exit_codes.EXIT_INTERRUPTED) == (0, 2, 130)


def test_the_commands_use_the_shared_codes() -> None:
    from pccl_agent.apps import render, serve

    assert serve.EXIT_SILENT == render.EXIT_NO_GL == exit_codes.EXIT_UNAVAILABLE
    assert serve.EXIT_USAGE == exit_codes.EXIT_USAGE


def test_sigterm_inside_the_block_is_an_interrupt_and_the_handler_comes_back() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), sigterm_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0.5)  # (not reached when the handler raised at once)
        pytest.fail("SIGTERM did not interrupt")
    assert signal.getsignal(signal.SIGTERM) is before
