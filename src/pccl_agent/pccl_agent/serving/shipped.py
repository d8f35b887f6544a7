"""The policy that ships with the package: what ``serve`` runs without ``--checkpoint``.

It is a committed run record's policy and config (see its README.md), installed as package
data, so a fresh ``pip install`` or a colcon workspace can serve without training first.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

SHIPPED_POLICY = "any-pose-dense-s0"
"""The folder under ``pccl_agent/policies/`` that ``serve`` uses by default."""


def shipped_policy_dir(name: str = SHIPPED_POLICY) -> Path:
    """The installed folder of shipped policy ``name`` (its policy.pt and config.yaml);
    FileNotFoundError naming it if the install lacks it."""
    folder = Path(str(files("pccl_agent").joinpath("policies", name)))
    if not (folder / "policy.pt").is_file() or not (folder / "config.yaml").is_file():
        raise FileNotFoundError(f"the shipped policy '{name}' is not installed at {folder} "
                                "(a package built without its package data?)")
    return folder
