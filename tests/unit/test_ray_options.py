"""The Ray options, checked before Ray loads: addresses, CPUs per run, runtime envs."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from pccl_agent.research.ray_options import add_ray_arguments, parse_address, ray_options


def _args(*argv: str, backend: bool = True) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_ray_arguments(parser, backend=backend)
    return parser.parse_args(argv)


@pytest.mark.parametrize("address", ["127.0.0.1:6379", "head.lab:10001", "ray://head:10001",
                                     "auto", "[::1]:6379"])
def test_cluster_addresses_are_taken(address: str) -> None:
    assert parse_address(address) == address


@pytest.mark.parametrize("address", ["head", "head:", ":6379", "head:port", "head:0",
                                     "head:70000", "ray://head"])
def test_malformed_addresses_are_refused_with_the_form_expected(address: str) -> None:
    with pytest.raises(ValueError, match="--address must be HOST:PORT"):
        parse_address(address)


def test_the_options_read_a_runtime_env_and_refuse_bad_ones(tmp_path: Path) -> None:
    env = tmp_path / "env.yaml"
    env.write_text("pip: [rich]\nenv_vars: {OMP_NUM_THREADS: '1'}\n")
    assert ray_options(_args("--runtime-env", str(env)), "p") == (
        {"pip": ["rich"], "env_vars": {"OMP_NUM_THREADS": "1"}}, None)
    assert ray_options(_args(), "p") == ({}, None)
    env.write_text("- a list\n")
    assert "expected a mapping" in ray_options(_args("--runtime-env", str(env)), "p")[1]
    env.write_text("pip: [unclosed\n")
    assert ray_options(_args("--runtime-env", str(env)), "p")[1].startswith("p: ")
    assert "No such file" in ray_options(
        _args("--runtime-env", str(tmp_path / "none.yaml")), "p")[1]
    assert "--cpus-per-run must be > 0" in ray_options(_args("--cpus-per-run", "0"), "p")[1]
    assert "--address must be" in ray_options(_args("--address", "head"), "p")[1]


def test_the_grid_has_a_backend_and_a_shared_root_and_tune_has_neither() -> None:
    grid = _args("--backend", "ray", "--shared-root", "/shared/runs")
    assert (grid.backend, grid.shared_root, grid.cpus_per_run) == ("ray", "/shared/runs", 1.0)
    search = _args(backend=False)
    assert not hasattr(search, "backend") and not hasattr(search, "shared_root")
    assert search.address is None and search.runtime_env is None
