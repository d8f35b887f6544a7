"""Machine facts: what a measured result depends on, and which machines round alike."""

from __future__ import annotations

from pccl_agent.training.machine import machine_facts, rounds_like_this_machine, source_commit


def test_facts_name_the_cpu_its_isa_and_the_numeric_libraries() -> None:
    facts = machine_facts()
    for key in ("cpu", "cpu_family", "isa", "cores", "python", "numpy", "torch", "mujoco",
                "pinocchio"):
        assert facts.get(key), key


def test_the_source_commit_is_this_checkout_or_says_unknown() -> None:
    commit = source_commit()
    assert set(commit) == {"commit", "dirty"}
    assert commit["commit"] == "unknown" or len(commit["commit"]) == 40


def test_only_a_machine_with_every_rounding_fact_equal_counts_as_this_one() -> None:
    here = machine_facts()
    assert rounds_like_this_machine(here)
    assert rounds_like_this_machine({**here, "cores": "64"})  # cores do not round
    assert not rounds_like_this_machine({**here, "isa": "SOMETHING_ELSE"})
    assert not rounds_like_this_machine({k: v for k, v in here.items() if k != "isa"})
    # a record made before the family was recorded could be another generation of the CPU
    assert not rounds_like_this_machine({k: v for k, v in here.items() if k != "cpu_family"})
    assert not rounds_like_this_machine(None)
