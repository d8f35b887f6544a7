"""One way to turn an untrusted value (YAML, a CLI ``--set``, a ROS parameter) into a config
field's type, so every entry point accepts and refuses the same things.

An int field takes an integer or an integral float (``2.0``), never ``1.7`` or a bool; a float
field takes any number but a bool; bool and str fields take only their own type; a tuple field
takes a list or tuple whose items follow the item type.
"""

from __future__ import annotations

import typing
from typing import Any


class FieldValueError(ValueError):
    """A value that does not fit its field; the message names the field (``where``)."""


def coerce_field(where: str, value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` names, or FieldValueError saying what was expected."""
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, (list, tuple)):
            raise FieldValueError(f"{where} must be a list, got {value!r}")
        item = typing.get_args(hint)[0]
        return tuple(coerce_field(where, v, item) for v in value)
    if hint is bool:
        if not isinstance(value, bool):
            raise FieldValueError(f"{where} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldValueError(f"{where} must be an integer, got {value!r}")
        if isinstance(value, float):
            if not value.is_integer():
                raise FieldValueError(f"{where} must be an integer, got {value!r}")
            return int(value)
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldValueError(f"{where} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise FieldValueError(f"{where} must be a string, got {value!r}")
        return value
    return value
