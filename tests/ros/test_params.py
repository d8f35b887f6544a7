"""declare_config: one ROS parameter per config field, its docstring as the description,
overrides coerced the way every entry point coerces them, and a bad value refused by name.

Each test makes a real rclpy node (own Context, own domain) with parameter overrides, as
``--ros-args -p name:=value`` would give it; no message crosses the graph.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from pccl_msgs_py.params import (
    InvalidParameterError,
    declare_config,
    describe_config,
    field_docs,
)

pytestmark = pytest.mark.ros


@dataclass
class Knobs:
    """A config with every kind of field ``declare_config`` handles or leaves alone."""

    rate_hz: float = 50.0
    """How often the thing runs, in hertz."""
    retries: int = 3
    """How many times it tries again."""
    verbose: bool = False
    mode: str = "kinematic"
    """Which model runs."""
    gains: tuple[float, ...] = (1.0, 2.0)
    """Per-joint gains."""
    table: np.ndarray = field(default_factory=lambda: np.zeros(2))
    """Not a parameter: arrays are not declared."""
    derived: float = field(default=0.0, init=False)

    def validate(self) -> Knobs:
        if self.rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        return self


def node_with(context, **overrides):
    params = [Parameter(name, value=value) for name, value in overrides.items()]
    return rclpy.create_node("params_test", context=context, parameter_overrides=params)


def test_field_docs_are_the_strings_under_the_fields() -> None:
    docs = field_docs(Knobs)
    assert docs["rate_hz"] == "How often the thing runs, in hertz."
    assert docs["gains"] == "Per-joint gains."
    assert "verbose" not in docs  # no string under it
    assert "mode" in docs and "derived" not in docs


def test_field_docs_of_a_class_without_source_is_empty() -> None:
    made = dataclasses.make_dataclass("Made", [("x", int, 1)])
    assert field_docs(made) == {}


def test_the_defaults_become_parameters_and_the_config(ros_context) -> None:
    node = node_with(ros_context)
    config = declare_config(node, Knobs)
    assert (config.rate_hz, config.retries, config.verbose, config.mode) == (
        50.0, 3, False, "kinematic")
    assert config.gains == (1.0, 2.0) and isinstance(config.gains, tuple)
    assert node.get_parameter("gains").value == [1.0, 2.0]
    described = node.describe_parameter("rate_hz")
    assert described.description == "How often the thing runs, in hertz."
    assert not node.has_parameter("table") and not node.has_parameter("derived")
    node.destroy_node()


def test_overrides_are_coerced_to_the_field_types(ros_context) -> None:
    node = node_with(ros_context, rate_hz=10, retries=4.0, gains=[3, 4], mode="dynamic")
    config = declare_config(node, Knobs)
    assert config.rate_hz == 10.0 and type(config.rate_hz) is float  # "-p rate_hz:=10"
    assert config.retries == 4 and type(config.retries) is int
    assert config.gains == (3.0, 4.0) and all(type(g) is float for g in config.gains)
    assert config.mode == "dynamic"
    node.destroy_node()


@pytest.mark.parametrize(("name", "value", "text"), [
    ("rate_hz", "fast", "parameter 'rate_hz' must be a number, got 'fast'"),
    ("retries", 1.5, "parameter 'retries' must be an integer, got 1.5"),
    ("verbose", 1, "parameter 'verbose' must be true or false, got 1"),
    ("mode", 7, "parameter 'mode' must be a string, got 7"),
])
def test_a_value_of_the_wrong_type_is_refused_by_name(ros_context, name: str, value: object,
                                                      text: str) -> None:
    node = node_with(ros_context, **{name: value})
    with pytest.raises(InvalidParameterError) as info:
        declare_config(node, Knobs)
    assert str(info.value) == text
    node.destroy_node()


def test_a_value_the_config_refuses_is_an_invalid_parameter(ros_context) -> None:
    node = node_with(ros_context, rate_hz=-1.0)
    with pytest.raises(InvalidParameterError, match=r"^invalid parameter: rate_hz must be > 0"):
        declare_config(node, Knobs)
    node.destroy_node()


def test_a_skipped_field_is_not_declared_and_keeps_its_default(ros_context) -> None:
    node = node_with(ros_context)
    config = declare_config(node, Knobs, skip=("mode",))
    assert not node.has_parameter("mode") and config.mode == "kinematic"
    assert node.has_parameter("retries")
    node.destroy_node()


def test_the_help_text_lists_each_parameter_with_default_and_doc() -> None:
    text = describe_config(Knobs, "Title line.")
    lines = text.splitlines()
    assert lines[0] == "Title line." and "--ros-args -p name:=value" in lines[2]
    assert "  rate_hz (default 50.0)" in lines
    assert "      How often the thing runs, in hertz." in lines
    assert "  gains (default (1.0, 2.0))" in lines
    assert "  verbose (default False)" in lines
    assert not any("table" in line for line in lines)
