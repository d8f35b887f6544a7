"""Untrusted configuration and goals: every input is accepted valid or refused with a
ConfigError / a reason, never another exception (train exits before anything starts)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_agent.config import ConfigError, ExperimentConfig, apply_overrides
from pccl_agent.task.validation import GoalValidator

SECTIONS = ["train", "task", "ddpg", "curriculum", "goals", "replay", "bogus"]
FIELDS = ["epochs", "seed", "reward", "gamma", "tau", "e0", "em", "alpha", "decay_epochs",
          "kind", "batch_size", "hidden", "wrist_coupling", "her_k", "sampling_lower", "x"]
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-10, 10), max_size=7), st.dictionaries(st.text(max_size=3),
                                                             st.integers(), max_size=2))
OVERRIDES = st.dictionaries(st.sampled_from(SECTIONS),
                            st.dictionaries(st.sampled_from(FIELDS), VALUES, max_size=3),
                            max_size=3)
TRIED = {"config": 0, "goals": 0}
VALIDATOR = GoalValidator()  # builds the reach envelope once


@settings(max_examples=500, deadline=None)
@given(OVERRIDES)
def test_any_config_mapping_is_valid_or_a_config_error(overrides) -> None:
    TRIED["config"] += 1
    config = ExperimentConfig()
    try:
        apply_overrides(config, overrides).validate()
    except ConfigError as exc:
        assert str(exc)  # a message a user can act on
    else:
        assert config.train.epochs >= 1 and 0 < config.ddpg.gamma <= 1


def test_a_non_mapping_file_is_a_config_error() -> None:
    for data in ([1, 2], "text", 3):
        try:
            apply_overrides(ExperimentConfig(), data)
        except ConfigError:
            continue
        raise AssertionError(f"{data!r} accepted")


FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=500, deadline=None)
@given(frame=st.sampled_from(["base_link", "map", "", "base"]),
       position=st.lists(FLOATS, min_size=0, max_size=4),
       quat=st.lists(FLOATS, min_size=0, max_size=5))
def test_any_goal_is_accepted_or_refused_with_a_reason(frame, position, quat) -> None:
    TRIED["goals"] += 1
    check = VALIDATOR.check(frame, position, quat)
    if check.ok:
        assert frame == "base_link" and len(position) == 3 and len(quat) == 4
        assert all(math.isfinite(v) for v in [*position, *quat])
        assert abs(float(np.linalg.norm(quat)) - 1.0) <= 1e-3
    else:
        assert check.reason


def test_report_case_counts() -> None:
    """Printed with -s: how many untrusted inputs the properties above tried."""
    print(f"\nuntrusted configs tried: {TRIED['config']}, goals tried: {TRIED['goals']}")
