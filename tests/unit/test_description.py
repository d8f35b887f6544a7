"""The shipped UR5e description: found wherever the package is installed, a URDF whose
joints are the contract's, in the contract's order."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from pccl_msgs_py.contract import JOINT_NAMES
from pccl_sim_bridge.description import ur5e_urdf_path


def test_the_urdf_is_shipped_and_names_the_ur_joints_in_order() -> None:
    path = ur5e_urdf_path()
    assert path.is_file() and path.name == "ur5e.urdf"
    root = ET.parse(path).getroot()
    assert root.tag == "robot"
    revolute = [j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"]
    assert tuple(revolute) == JOINT_NAMES
    links = {link.get("name") for link in root.iter("link")}
    assert {"base_link", "tool0"} <= links


def test_a_missing_description_says_how_to_fix_it(monkeypatch, tmp_path) -> None:
    import pccl_sim_bridge.description as description

    monkeypatch.setattr(description, "files", lambda package: tmp_path)
    with pytest.raises(FileNotFoundError, match="reinstall pccl_sim_bridge") as info:
        ur5e_urdf_path()
    assert str(tmp_path / "ur5e.urdf") in str(info.value)
