"""Precision schedules: the paper's formula, the invariants every kind keeps, validation."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_curriculum.schedules import (
    EPOCH_KINDS,
    KINDS,
    ScheduleConfig,
    ScheduleConfigError,
    epsilon_at,
    epsilon_curve,
)

PARAMS_FILE = Path(__file__).parents[2] / "src/pccl_curriculum/config/curriculum.yaml"


@st.composite
def configs(draw: st.DrawFn, kinds: tuple[str, ...] = EPOCH_KINDS) -> ScheduleConfig:
    """Random valid configs, em == e0 included, tiny and large s, steps above and below s."""
    em = draw(st.floats(1e-4, 1.0))
    gap = draw(st.one_of(st.just(0.0), st.floats(1e-9, 2.0)))
    return ScheduleConfig(
        kind=draw(st.sampled_from(kinds)),
        e0=em + gap,
        em=em,
        decay_epochs=draw(st.integers(1, 5000)),
        alpha=draw(st.floats(0.05, 10.0)),
        steps=draw(st.integers(1, 60)),
    ).validate()


# --- the paper's numbers ----------------------------------------------------------------


def test_defaults_are_the_papers_dense_setup() -> None:
    c = ScheduleConfig(em=0.02)
    assert (c.kind, c.e0, c.decay_epochs, c.alpha) == ("power", 0.15, 1000, 0.8)
    assert c.validate() is c


@pytest.mark.parametrize(
    ("epoch", "expected"),
    [
        # 0.02 + ((1000 - k) / 1000) ** 0.8 * 0.13, worked out by hand:
        (0, 0.15),
        (100, 0.1394915954),  # 0.9^0.8 = 0.919166 -> 0.02 + 0.119492
        (500, 0.0946653931),  # 0.5^0.8 = 0.574349 -> 0.02 + 0.074665
        (900, 0.0406036115),  # 0.1^0.8 = 0.158489 -> 0.02 + 0.020604
        (1000, 0.02),
        (2999, 0.02),
    ],
)
def test_power_matches_the_paper_dense(epoch: int, expected: float) -> None:
    assert epsilon_at(ScheduleConfig(em=0.02), epoch) == pytest.approx(expected, abs=1e-9)


def test_power_hand_values_are_right() -> None:
    """The literals above really are 0.02 + x^0.8 * 0.13 (guards the hand arithmetic)."""
    assert math.isclose(0.5**0.8, 0.5743491775, rel_tol=1e-9)
    assert math.isclose(0.1**0.8, 0.1584893192, rel_tol=1e-9)
    assert math.isclose(0.9**0.8, 0.9191661188, rel_tol=1e-9)


def test_power_matches_the_paper_sparse() -> None:
    sparse = ScheduleConfig(e0=0.25, em=0.02, decay_epochs=2500)
    assert epsilon_at(sparse, 0) == 0.25
    assert epsilon_at(sparse, 1250) == pytest.approx(0.02 + 0.5743491775 * 0.23, abs=1e-9)
    assert epsilon_at(sparse, 2500) == 0.02


def test_linear_is_power_with_alpha_one_whatever_alpha_says() -> None:
    k = np.arange(0, 1200)
    linear = epsilon_curve(ScheduleConfig(kind="linear", alpha=3.0), k)
    np.testing.assert_array_equal(linear, epsilon_curve(ScheduleConfig(alpha=1.0), k))
    assert linear[250] == pytest.approx(0.05 + 0.75 * 0.10)


@pytest.mark.parametrize("alpha", [0.3, 0.8, 0.99])
def test_alpha_below_one_decays_slower_than_linear(alpha: float) -> None:
    """((s-k)/s)^alpha > (s-k)/s on (0, s) for alpha < 1: epsilon stays loose longer."""
    k = np.arange(1, 1000)
    power = epsilon_curve(ScheduleConfig(alpha=alpha), k)
    linear = epsilon_curve(ScheduleConfig(kind="linear"), k)
    assert np.all(power > linear)


@pytest.mark.parametrize("alpha", [1.01, 2.0, 5.0])
def test_alpha_above_one_decays_faster_than_linear(alpha: float) -> None:
    k = np.arange(1, 1000)
    power = epsilon_curve(ScheduleConfig(alpha=alpha), k)
    linear = epsilon_curve(ScheduleConfig(kind="linear"), k)
    assert np.all(power < linear)


def test_exponential_leaves_one_percent_of_the_gap_before_s() -> None:
    c = ScheduleConfig(kind="exponential", em=0.02)
    gap = 0.15 - 0.02
    assert epsilon_at(c, 500) == pytest.approx(0.02 + 0.1 * gap)  # half way: sqrt(1 %)
    assert (epsilon_at(c, 999) - 0.02) / gap == pytest.approx(0.01 ** (999 / 1000))
    assert epsilon_at(c, 1000) == 0.02  # the last 1 % goes at k = s, like every kind


def test_step_has_equal_drops_and_reaches_em_at_s() -> None:
    c = ScheduleConfig(kind="step", em=0.02, decay_epochs=10, steps=5)
    got = epsilon_curve(c, np.arange(12))
    want = [0.15, 0.15, 0.124, 0.124, 0.098, 0.098, 0.072, 0.072, 0.046, 0.046, 0.02, 0.02]
    np.testing.assert_allclose(got, want, atol=1e-12)


@given(configs(kinds=("step",)))
@settings(max_examples=50, deadline=None)
def test_step_has_at_most_steps_plateaus_before_s(c: ScheduleConfig) -> None:
    before = epsilon_curve(c, np.arange(c.decay_epochs))
    assert len(np.unique(before)) <= c.steps


def test_constant_is_the_fixed_precision_baseline() -> None:
    c = ScheduleConfig(kind="constant", em=0.02)
    assert np.all(epsilon_curve(c, np.arange(0, 3000, 7)) == 0.02)


# --- invariants of every kind -----------------------------------------------------------


@given(configs())
@settings(max_examples=300, deadline=None)
def test_invariants_hold_for_every_kind(c: ScheduleConfig) -> None:
    s = c.decay_epochs
    start = epsilon_at(c, 0)
    assert start == (c.em if c.kind == "constant" else c.e0)  # exact, not approximate
    assert epsilon_at(c, s) == c.em
    assert epsilon_at(c, s + 1) == c.em
    assert epsilon_at(c, 10 * s + 12345) == c.em
    curve = epsilon_curve(c, np.arange(0, s + 5))
    assert np.all(np.diff(curve) <= 0), "epsilon must never increase"
    assert np.all((curve >= c.em) & (curve <= c.e0))
    assert curve.dtype == np.float64


@given(configs(), st.integers(0, 10_000))
@settings(max_examples=100, deadline=None)
def test_epsilon_at_agrees_with_the_curve(c: ScheduleConfig, k: int) -> None:
    assert epsilon_at(c, k) == epsilon_curve(c, np.array([k]))[0]
    assert isinstance(epsilon_at(c, k), float)


def test_curve_keeps_shape_and_accepts_integral_floats() -> None:
    c = ScheduleConfig(em=0.02)
    k = np.arange(12).reshape(3, 4)
    assert epsilon_curve(c, k).shape == (3, 4)
    np.testing.assert_array_equal(epsilon_curve(c, k.astype(float)), epsilon_curve(c, k))
    assert epsilon_at(c, np.int64(500)) == epsilon_at(c, 500)


# --- refusals -----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_negative_epoch_is_refused(kind: str) -> None:
    c = ScheduleConfig(kind=kind)
    with pytest.raises(ValueError, match="epoch"):
        epsilon_at(c, -1)
    with pytest.raises(ValueError, match="epoch"):
        epsilon_curve(c, np.array([3, -2]))


@pytest.mark.parametrize("epoch", [1.5, 2.0, True, "3"])
def test_non_integer_epoch_is_refused(epoch: object) -> None:
    with pytest.raises(TypeError):
        epsilon_at(ScheduleConfig(), epoch)  # type: ignore[arg-type]


def test_fractional_epochs_in_a_curve_are_refused() -> None:
    with pytest.raises(ValueError, match="integers"):
        epsilon_curve(ScheduleConfig(), np.array([0.0, 0.5]))


@pytest.mark.parametrize(
    ("field", "changes"),
    [
        ("kind", {"kind": "cubic"}),
        ("kind", {"kind": "Power"}),
        ("e0", {"e0": 0.0}),
        ("e0", {"e0": -0.1}),
        ("e0", {"e0": float("nan")}),
        ("e0", {"e0": float("inf")}),
        ("e0", {"e0": "0.15"}),
        ("em", {"em": 0.0}),
        ("em", {"em": -0.02}),
        ("em", {"em": 0.2}),  # above e0
        ("decay_epochs", {"decay_epochs": 0}),
        ("decay_epochs", {"decay_epochs": 10.0}),
        ("decay_epochs", {"decay_epochs": True}),
        ("alpha", {"alpha": 0.0}),
        ("alpha", {"alpha": -1.0}),
        ("steps", {"steps": 0}),
        ("steps", {"steps": 2.5}),
    ],
)
def test_validate_names_the_offending_field(field: str, changes: dict[str, object]) -> None:
    bad = dataclasses.replace(ScheduleConfig(), **changes)
    with pytest.raises(ScheduleConfigError) as info:
        bad.validate()
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}:")
    assert isinstance(info.value, ValueError)
    with pytest.raises(ScheduleConfigError):  # never silently used
        epsilon_at(bad, 0)


def test_em_equal_to_e0_is_valid() -> None:
    c = ScheduleConfig(e0=0.05, em=0.05).validate()
    assert np.all(epsilon_curve(c, np.arange(2000)) == 0.05)


# --- documentation and packaging ----------------------------------------------------------


def test_every_field_has_a_docstring() -> None:
    """They are the --help text and the ROS parameter descriptions."""
    from pccl_msgs_py.params import field_docs  # imports rclpy: keep it out of module scope

    docs = field_docs(ScheduleConfig)
    assert list(docs) == [f.name for f in dataclasses.fields(ScheduleConfig)]
    assert all(len(text) > 10 for text in docs.values()), docs


def test_params_file_matches_the_dataclass_defaults() -> None:
    """The shipped YAML must not drift from ScheduleConfig (same names, values and types)."""
    data = yaml.safe_load(PARAMS_FILE.read_text())
    (params,) = (v["ros__parameters"] for k, v in data.items() if k.endswith("curriculum_node"))
    defaults = dataclasses.asdict(ScheduleConfig())
    assert params == defaults
    assert {k: type(v) for k, v in params.items()} == {k: type(v) for k, v in defaults.items()}


def test_schedules_never_import_rclpy() -> None:
    """The core is ROS-free: it imports (and the package imports) with rclpy blocked."""
    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        "import pccl_curriculum, pccl_curriculum.schedules as s\n"
        "assert s.epsilon_at(s.ScheduleConfig(), 0) == 0.15\n"
        "assert not [m for m in sys.modules if m.startswith('rclpy.')]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# --- the adaptive kind --------------------------------------------------------------------
ADAPTIVE = ScheduleConfig(kind="adaptive", e0=0.2, em=0.05, adaptive_target=0.5,
                          adaptive_window=3, adaptive_factor=0.5)


def test_adaptive_tightens_only_after_a_successful_window() -> None:
    from pccl_curriculum.schedules import adaptive_epsilons

    successes = [0.9, 0.9, 0.9,  # window 1 full and good -> 0.1 from epoch 3
                 0.0, 0.9, 0.9,  # mean 0.6 >= 0.5 -> 0.05 (floored at em) from epoch 6
                 1.0, 1.0, 1.0]  # at em: stays
    eps = adaptive_epsilons(ADAPTIVE, successes)
    np.testing.assert_allclose(eps, [0.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 0.05])
    slow = adaptive_epsilons(ADAPTIVE, [0.4] * 9)  # never good enough
    np.testing.assert_array_equal(slow, np.full(10, 0.2))
    assert epsilon_at(ADAPTIVE, 3, successes) == 0.1
    assert epsilon_at(ADAPTIVE, 0) == 0.2  # the first epoch needs no history


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), max_size=120), st.floats(0.05, 1.0),
       st.integers(1, 12), st.floats(0.1, 0.95))
def test_adaptive_is_monotone_bounded_and_causal(successes: list[float], target: float,
                                                 window: int, factor: float) -> None:
    from pccl_curriculum.schedules import adaptive_epsilons

    c = ScheduleConfig(kind="adaptive", e0=0.25, em=0.02, adaptive_target=target,
                       adaptive_window=window, adaptive_factor=factor)
    eps = adaptive_epsilons(c, successes)
    assert eps[0] == 0.25
    assert np.all(np.diff(eps) <= 0) and np.all(eps >= 0.02) and np.all(eps <= 0.25)
    for k in range(len(successes) + 1):  # eps(k) depends on epochs before k only
        assert epsilon_at(c, k, successes[:k] + [0.5] * 3) == eps[k]


def test_adaptive_refuses_missing_or_invalid_history() -> None:
    from pccl_curriculum.schedules import adaptive_epsilons

    with pytest.raises(ValueError, match="needs the training success"):
        epsilon_at(ADAPTIVE, 5, [1.0] * 4)
    with pytest.raises(ValueError, match="needs the training success"):
        epsilon_at(ADAPTIVE, 1)
    for bad in ([1.5], [float("nan")], [-0.1]):
        with pytest.raises(ValueError, match="success rates"):
            adaptive_epsilons(ADAPTIVE, bad)
    with pytest.raises(ScheduleConfigError, match="adaptive"):
        epsilon_curve(ADAPTIVE, np.arange(3))
    for field, value in (("adaptive_target", 0.0), ("adaptive_factor", 1.0),
                         ("adaptive_window", 0)):
        with pytest.raises(ScheduleConfigError, match=field):
            dataclasses.replace(ADAPTIVE, **{field: value}).validate()
