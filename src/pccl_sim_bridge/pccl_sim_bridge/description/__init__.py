"""Where the one UR5e description lives, for Pinocchio and MuJoCo alike."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def ur5e_urdf_path() -> Path:
    """Path of the shipped UR5e URDF (works from a source tree, a wheel and colcon)."""
    path = Path(str(files("pccl_sim_bridge.description") / "ur5e.urdf"))
    if not path.is_file():
        raise FileNotFoundError(f"UR5e description missing at {path}: reinstall pccl_sim_bridge")
    return path
