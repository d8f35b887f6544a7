"""One ROS parameter per config-dataclass field, declared and read in one place.

Nodes build their component's config with ``declare_config(node, ConfigClass)``; a value
of the wrong type or out of range raises ``InvalidParameterError`` naming the parameter,
and the node's ``main`` refuses to start.
"""

from __future__ import annotations

import dataclasses
import itertools
import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from pccl_msgs_py.coercion import FieldValueError, coerce_field

T = TypeVar("T")


class InvalidParameterError(ValueError):
    """A ROS parameter that cannot become a valid config value."""


def field_docs(config_cls: type) -> dict[str, str]:
    """Field docstrings (the string literal under each field) of a dataclass."""
    import ast
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(config_cls)))
    except (OSError, TypeError):
        return {}
    docs: dict[str, str] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for prev, node in itertools.pairwise(body):
        if (isinstance(prev, ast.AnnAssign) and isinstance(prev.target, ast.Name)
                and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


def _ros_value(value: Any) -> Any:
    """A dataclass default as a value ROS can declare (tuples become lists)."""
    if isinstance(value, tuple):
        return [float(v) for v in value]
    return value


def declare_config(node: Node, config_cls: type[T], skip: tuple[str, ...] = ()) -> T:
    """Declare one parameter per field of ``config_cls`` and build the config from them."""
    hints = typing.get_type_hints(config_cls)
    docs = field_docs(config_cls)
    defaults = config_cls()
    values: dict[str, Any] = {}
    for field in dataclasses.fields(config_cls):
        if field.name in skip or not field.init:
            continue
        default = getattr(defaults, field.name)
        if not isinstance(default, (bool, int, float, str, tuple)):
            continue  # arrays and nested objects are not parameters
        # dynamic_typing: "-p control_period:=1" (an int) is coerced below instead of
        # being refused by rclpy with a type-mismatch traceback.
        descriptor = ParameterDescriptor(description=docs.get(field.name, ""),
                                         dynamic_typing=True)
        try:
            raw = node.declare_parameter(field.name, _ros_value(default), descriptor).value
        except Exception as exc:  # rclpy raises several types for a bad override
            raise InvalidParameterError(f"parameter '{field.name}': {exc}") from exc
        values[field.name] = _coerce(field.name, raw, hints[field.name])
    config = config_cls(**values)
    validate = getattr(config, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as exc:
            raise InvalidParameterError(f"invalid parameter: {exc}") from exc
    return config


def _coerce(name: str, raw: Any, hint: Any) -> Any:
    try:
        return coerce_field(f"parameter '{name}'", raw, hint)
    except FieldValueError as exc:
        raise InvalidParameterError(str(exc)) from exc


def describe_config(config_cls: type, title: str) -> str:
    """A --help text listing every parameter with its default and docstring."""
    docs = field_docs(config_cls)
    defaults = config_cls()
    lines = [title, "", "ROS parameters (set with --ros-args -p name:=value):"]
    for field in dataclasses.fields(config_cls):
        default = getattr(defaults, field.name)
        if not isinstance(default, (bool, int, float, str, tuple)):
            continue
        lines.append(f"  {field.name} (default {default!r})")
        if field.name in docs:
            lines.append(f"      {docs[field.name]}")
    return "\n".join(lines)
