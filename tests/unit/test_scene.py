"""The viewer's scene core (``pccl_sim_bridge.viewer.scene``): the URDF's shapes, placed by
the project's FK, form one connected arm in every pose, and the poses are the FK's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge.description import ur5e_urdf_path
from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.viewer.scene import (
    ArmScene,
    Visual,
    matrix_to_wxyz,
    read_visuals,
    shape_mesh,
    xyzw_to_wxyz,
)

CHAIN = ("base_link_inertia", "shoulder_link", "upper_arm_link", "forearm_link",
         "wrist_1_link", "wrist_2_link", "wrist_3_link")
TOUCH_TOL = 0.002  # m: shapes this close count as joined


@pytest.fixture(scope="module")
def scene() -> ArmScene:
    return ArmScene()


def poses() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [np.zeros(6), np.asarray(PAPER_INITIAL_POSE),
            *rng.uniform(-np.pi, np.pi, size=(6, 6))]


def test_every_moving_link_has_a_shape_with_the_urdf_colour(scene: ArmScene) -> None:
    assert set(CHAIN) <= set(scene.links)
    rgba = {v.rgba for v in scene.visuals}
    assert (0.47, 0.64, 0.8, 1.0) in rgba  # the joint housings' material
    assert all(len(c) == 4 and all(0 <= x <= 1 for x in c) for c in rgba)


def _inside(points: np.ndarray, visual: Visual, pose: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether any of ``points`` (N, 3, base_link) lies in ``visual`` (a cylinder) placed
    at its link's ``pose`` (position, rotation), within TOUCH_TOL."""
    p, r = pose
    local = (points - p) @ r  # into the link frame
    local = (local - visual.position) @ visual.rotation  # into the shape frame
    radius, length = visual.size
    radial = np.hypot(local[:, 0], local[:, 1])
    return bool(np.any((radial <= radius + TOUCH_TOL)
                       & (np.abs(local[:, 2]) <= length / 2 + TOUCH_TOL)))


def _pieces(scene: ArmScene, q: np.ndarray) -> int:
    """How many separate pieces the arm's shapes make at ``q`` (1 = one joined arm)."""
    placements = dict(zip(scene.links, scene.kinematics.frame_placements(q, scene.links),
                          strict=True))
    world = scene.world_vertices(q)
    n = len(scene.visuals)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(n):
        for j in range(n):
            vj = scene.visuals[j]
            if i != j and _inside(world[i], vj, placements[vj.link]):
                parent[root(i)] = root(j)
    return len({root(i) for i in range(n)})


@pytest.mark.parametrize("q", poses(), ids=lambda q: ",".join(f"{v:.1f}" for v in q))
def test_the_shapes_join_into_one_arm_in_any_pose(scene: ArmScene, q: np.ndarray) -> None:
    assert all(v.kind == "cylinder" for v in scene.visuals)
    assert _pieces(scene, q) == 1


def test_a_missing_housing_shows_as_a_broken_arm(tmp_path: Path) -> None:
    """The check above can fail: drop the elbow housings and the arm falls in two."""
    text = ur5e_urdf_path().read_text()
    for xyz in ('"-0.425 0 0.12"', '"0 0 0.02"'):
        start = text.index(f"<origin xyz={xyz}")
        begin = text.rindex("<visual>", 0, start)
        text = text[:begin] + text[text.index("</visual>", start) + len("</visual>"):]
    broken = tmp_path / "broken.urdf"
    broken.write_text(text)
    assert _pieces(ArmScene(broken), np.zeros(6)) == 2


def test_link_and_tool_poses_are_the_fk(scene: ArmScene) -> None:
    kinematics = UR5eKinematics()
    for q in poses():
        position, wxyz = scene.tool_pose(q)
        fk = kinematics.fk(q)
        np.testing.assert_allclose(position, fk.position, atol=1e-12)
        np.testing.assert_allclose(wxyz, xyzw_to_wxyz(fk.quat_xyzw), atol=1e-9)
        links = scene.link_poses(q)
        (wrist3, _), = kinematics.frame_placements(q, ("wrist_3_link",))
        np.testing.assert_allclose(links["wrist_3_link"][0], wrist3, atol=1e-12)
        assert set(links) == set(scene.links)


def test_matrix_to_wxyz_matches_pinocchio_on_every_branch() -> None:
    rng = np.random.default_rng(3)
    rotations = [pin.exp3(rng.normal(size=3) * s) for s in (0.1, 1.0, 3.0) for _ in range(30)]
    rotations += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
                  np.diag([-1.0, -1.0, 1.0])]  # trace -1: the three non-w branches
    for r in rotations:
        x, y, z, w = pin.SE3ToXYZQUAT(pin.SE3(r, np.zeros(3)))[3:]
        expected = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        got = matrix_to_wxyz(r)
        assert np.allclose(got, expected, atol=1e-9) or (abs(w) < 1e-9 and np.allclose(
            got, -expected, atol=1e-9))


def test_cylinder_mesh_is_closed_outward_and_placed() -> None:
    visual = Visual("l", "cylinder", (0.05, 0.2), np.array([0.1, 0.0, 0.0]),
                    pin.exp3(np.array([0.0, np.pi / 2, 0.0])), (1, 1, 1, 1))
    vertices, faces = shape_mesh(visual)
    local = (vertices - visual.position) @ visual.rotation
    radial = np.hypot(local[:, 0], local[:, 1])
    rim = np.abs(np.abs(local[:, 2]) - 0.1) < 1e-6
    assert np.allclose(radial[rim & (radial > 1e-9)], 0.05, atol=1e-6)
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = tri.mean(axis=1) - visual.position
    assert np.all(np.einsum("ij,ij->i", normals, outward) > 0)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # every edge shared by two faces: watertight


def test_a_mesh_visual_is_refused_by_name(tmp_path: Path) -> None:
    urdf = tmp_path / "mesh.urdf"
    urdf.write_text('<robot name="r"><link name="a"><visual><geometry>'
                    '<mesh filename="a.stl"/></geometry></visual></link></robot>')
    with pytest.raises(ValueError, match="link a: cannot draw a <mesh>"):
        read_visuals(urdf)
