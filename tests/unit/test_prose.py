"""The report's prose template: chunks by name and kind, fields filled, gaps refused."""

from __future__ import annotations

import pytest

from pccl_agent.research import prose


def test_a_paragraph_is_one_line_with_its_fields_filled() -> None:
    text = prose.paragraph("earlier_revision", recipe="precise")
    assert "\n" not in text and "precise" in text and "$" not in text


def test_a_missing_field_an_unknown_chunk_and_the_wrong_kind_are_refused() -> None:
    with pytest.raises(KeyError):
        prose.paragraph("earlier_revision")  # its $recipe has no value
    with pytest.raises(KeyError):
        prose.paragraph("no_such_paragraph")
    with pytest.raises(KeyError, match="not a block"):
        prose.block("spread")
