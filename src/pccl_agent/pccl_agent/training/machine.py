"""The facts about a machine and a source tree that a measured result depends on.

Recorded in each experiment run's provenance (runs of one grid can come from different
machines once records carry them across clones), and the commit again at every resume of a
run (``Trainer.restore``), and printed in the report.
"""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path


def _cpuinfo_field(name: str) -> str:
    """The first ``name`` field of /proc/cpuinfo, or "unknown" where there is none."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == name:
                return value.strip()
    except OSError:
        pass
    return "unknown"


def cpu_model() -> str:
    """The CPU's ``model name`` (/proc/cpuinfo), or "unknown"."""
    return _cpuinfo_field("model name")


def cpu_family() -> str:
    """The CPU's ``cpu family`` number (/proc/cpuinfo), or "unknown": a VM's model name can
    be just "AMD EPYC" for two generations (families 25 and 26) that round float32 kernels
    differently."""
    return _cpuinfo_field("cpu family")


def vector_isa() -> str:
    """The instruction set torch's CPU kernels dispatch to (AVX2, AVX512, ...): two CPUs of
    one model name can differ here, and with it the rounding of every float32 kernel."""
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # no torch, or one without the query: not a fact this machine gives
        return "unknown"


def machine_facts() -> dict[str, str]:
    """CPU model, family and vector ISA, core count, Python and the numeric libraries'
    versions."""
    versions = {}
    for module in ("numpy", "torch", "mujoco", "pinocchio"):
        try:
            versions[module] = __import__(module).__version__
        except Exception:  # a missing or broken library is a fact too: left out
            continue
    return {"cpu": cpu_model(), "cpu_family": cpu_family(), "isa": vector_isa(),
            "cores": str(os.cpu_count()), "python": platform.python_version(), **versions}


ROUNDING_FACTS = ("cpu", "cpu_family", "isa", "numpy", "torch", "mujoco", "pinocchio")
"""The machine facts that decide how a float computation rounds (not the core count)."""


def rounds_like_this_machine(facts: dict[str, str] | None) -> bool:
    """Whether a result made on a machine with ``facts`` must repeat here bit for bit: every
    rounding fact recorded and equal to this machine's."""
    if not facts:
        return False
    here = machine_facts()
    return all(key in facts and facts[key] == here.get(key) for key in ROUNDING_FACTS)


def source_commit() -> dict[str, str | bool]:
    """The git commit of the code this process executes (and whether it had local changes);
    "unknown" outside a git checkout (an installed package)."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], check=True,
                                capture_output=True, text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                     "--untracked-files=no"], check=True, capture_output=True,
                                    text=True).stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        return {"commit": "unknown", "dirty": True}
    return {"commit": commit, "dirty": dirty}
