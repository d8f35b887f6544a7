"""coerce_field: the one path config files, --set and ROS parameters take into a field."""

from __future__ import annotations

import pytest

from pccl_msgs_py.coercion import FieldValueError, coerce_field


@pytest.mark.parametrize("value, hint, want", [
    (3, int, 3), (2.0, int, 2), (1, float, 1.0), (0.5, float, 0.5), (True, bool, True),
    ("ros", str, "ros"), ([1, 2.0], tuple[int, ...], (1, 2)),
    ((0.1, 2), tuple[float, ...], (0.1, 2.0)),
])
def test_values_that_fit_come_back_as_the_fields_type(value, hint, want) -> None:
    got = coerce_field("train.x", value, hint)
    assert got == want and type(got) is type(want)
    if isinstance(want, tuple):
        assert all(type(g) is type(w) for g, w in zip(got, want, strict=True))


@pytest.mark.parametrize("value, hint, words", [
    (1.7, int, "must be an integer, got 1.7"), (True, int, "integer"), ("3", int, "integer"),
    (False, float, "number"), ("0.5", float, "number"), (1, bool, "true or false"),
    (3, str, "string"), (5, tuple[int, ...], "must be a list"),
    ([1, 1.5], tuple[int, ...], "integer, got 1.5"),
])
def test_values_that_do_not_fit_are_refused_naming_the_field(value, hint, words) -> None:
    with pytest.raises(FieldValueError, match=r"^train\.x ") as info:
        coerce_field("train.x", value, hint)
    assert words in str(info.value)
