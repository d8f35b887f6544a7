"""The facts about a machine that a measured wall time depends on.

Recorded in each experiment run's provenance (runs of one grid can come from different
machines once records carry them across clones) and printed at the top of the report.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The first ``model name`` of /proc/cpuinfo, or "unknown" where there is none."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def machine_facts() -> dict[str, str]:
    """CPU model, core count, Python and the versions of the numeric libraries."""
    versions = {}
    for module in ("numpy", "torch", "mujoco", "pinocchio"):
        try:
            versions[module] = __import__(module).__version__
        except Exception:  # a missing or broken library is a fact too: left out
            continue
    return {"cpu": cpu_model(), "cores": str(os.cpu_count()),
            "python": platform.python_version(), **versions}
