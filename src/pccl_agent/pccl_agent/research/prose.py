"""The report's fixed prose, kept in ``templates/report.md`` so it reads and edits as text.

The template is a series of chunks, each opened by a marker line ``<!-- KIND: NAME -->``: a
``paragraph`` is wrapped text that becomes one line of the report, a ``block`` keeps its
line breaks (lists, code). Both are ``string.Template`` text whose ``$name`` fields the
report fills in.
"""

from __future__ import annotations

import re
from functools import cache
from importlib.resources import files
from string import Template

TEMPLATE = "templates/report.md"
"""The template file, relative to this package (installed as package data)."""
_MARKER = re.compile(r"^<!-- (paragraph|block): (\w+) -->$", re.MULTILINE)


@cache
def _chunks() -> dict[str, tuple[str, Template]]:
    """Every chunk of the template by name: its kind and its text, read once per process."""
    text = files(__package__).joinpath(TEMPLATE).read_text(encoding="utf-8")
    markers = list(_MARKER.finditer(text))
    chunks = {}
    for marker, following in zip(markers, [*markers[1:], None], strict=True):
        body = text[marker.end():following.start() if following else len(text)].strip("\n")
        kind, name = marker.groups()
        chunks[name] = (kind, Template(" ".join(body.split("\n")) if kind == "paragraph"
                                       else body))
    return chunks


def _fill(kind: str, name: str, values: dict[str, object]) -> str:
    """The chunk ``name`` with ``values`` filled in, checked to be of ``kind``."""
    found, template = _chunks()[name]
    if found != kind:
        raise KeyError(f"{TEMPLATE}: chunk {name!r} is a {found}, not a {kind}")
    return template.substitute({key: str(value) for key, value in values.items()})


def paragraph(name: str, **values: object) -> str:
    """One paragraph of the report as one markdown line, so tables and lists stay apart.

    Args:
        name: The chunk's name in the template.
        **values: The template's ``$name`` fields.

    Returns:
        The paragraph's text with its lines joined by single spaces.

    Raises:
        KeyError: No such paragraph, or a field without a value.
    """
    return _fill("paragraph", name, values)


def block(name: str, **values: object) -> list[str]:
    """A block of the report line by line, its line breaks kept (lists, code).

    Args:
        name: The chunk's name in the template.
        **values: The template's ``$name`` fields.

    Returns:
        The block's lines, without a trailing empty line.

    Raises:
        KeyError: No such block, or a field without a value.
    """
    return _fill("block", name, values).split("\n")
