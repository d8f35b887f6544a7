"""The arm as something to draw: the URDF's visual shapes and where each one is for a joint
vector, with no ROS and no browser.

The shapes are read from the one UR5e description (``<visual>`` elements: cylinders, boxes,
spheres, each with its origin and material colour) and placed by the one FK (Pinocchio's
frames of the same URDF), so what the viewer draws is what the simulator simulates and
what RViz or Foxglove would draw from the same file.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pccl_msgs_py.contract import TOOL_FRAME
from pccl_sim_bridge.description import ur5e_urdf_path
from pccl_sim_bridge.kinematics import UR5eKinematics

DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)
"""A visual without a material colour."""
CYLINDER_SECTIONS = 40
"""Facets round a cylinder: smooth at the viewer's distances, ~160 triangles a cylinder."""


@dataclass(frozen=True)
class Visual:
    """One shape of a link, in the link's frame."""

    link: str
    kind: str  # "cylinder" | "box" | "sphere"
    size: tuple[float, ...]  # cylinder (radius, length) | box (x, y, z) | sphere (radius,)
    position: np.ndarray  # (3,) origin in the link frame, m
    rotation: np.ndarray  # (3, 3) orientation in the link frame
    rgba: tuple[float, float, float, float]


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _floats(text: str | None, count: int, default: float = 0.0) -> list[float]:
    values = [float(v) for v in (text or "").split()] or [default] * count
    if len(values) != count:
        raise ValueError(f"expected {count} numbers, got '{text}'")
    return values


def read_visuals(urdf_path: Path | None = None) -> list[Visual]:
    """Every ``<visual>`` of the URDF, in file order; ValueError for a mesh or a shape this
    reader does not know (the stack's description uses none)."""
    root = ET.parse(urdf_path or ur5e_urdf_path()).getroot()
    colours = {m.get("name"): m.find("color") for m in root.findall("material")}
    visuals = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            xyz = _floats(None if origin is None else origin.get("xyz"), 3)
            rpy = _floats(None if origin is None else origin.get("rpy"), 3)
            geometry = visual.find("geometry")
            shape = None if geometry is None else next(iter(geometry), None)
            if shape is None:
                raise ValueError(f"link {link.get('name')}: a visual without geometry")
            if shape.tag == "cylinder":
                size = (float(shape.get("radius")), float(shape.get("length")))
            elif shape.tag == "box":
                size = tuple(_floats(shape.get("size"), 3))
            elif shape.tag == "sphere":
                size = (float(shape.get("radius")),)
            else:
                raise ValueError(f"link {link.get('name')}: cannot draw a <{shape.tag}>")
            material = visual.find("material")
            colour = None if material is None else (
                material.find("color") if material.find("color") is not None
                else colours.get(material.get("name")))
            rgba = DEFAULT_RGBA if colour is None else tuple(_floats(colour.get("rgba"), 4))
            visuals.append(Visual(link.get("name"), shape.tag, size, np.array(xyz),
                                  _rpy_matrix(*rpy), rgba))
    return visuals


def shape_mesh(visual: Visual) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of ``visual`` in its link's frame: vertices (V, 3) float32, faces (F, 3)
    int32 counter-clockwise seen from outside."""
    if visual.kind == "cylinder":
        vertices, faces = _cylinder(*visual.size)
    elif visual.kind == "box":
        vertices, faces = _box(np.asarray(visual.size))
    else:
        vertices, faces = _sphere(visual.size[0])
    placed = vertices @ visual.rotation.T + visual.position
    return placed.astype(np.float32), faces.astype(np.int32)


def _cylinder(radius: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z, centred on the origin."""
    n = CYLINDER_SECTIONS
    angle = 2 * np.pi * np.arange(n) / n
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    bottom = np.column_stack([ring, np.full(n, -length / 2)])
    top = np.column_stack([ring, np.full(n, length / 2)])
    vertices = np.vstack([bottom, top, [[0, 0, -length / 2]], [[0, 0, length / 2]]])
    i = np.arange(n)
    j = (i + 1) % n
    side = np.concatenate([np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)])
    caps = np.concatenate([np.stack([np.full(n, 2 * n), j, i], 1),
                           np.stack([np.full(n, 2 * n + 1), n + i, n + j], 1)])
    return vertices, np.concatenate([side, caps])


def _box(size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return corners, faces


def _sphere(radius: float, rings: int = 12, sections: int = 24) -> tuple[np.ndarray, np.ndarray]:
    theta = np.linspace(0, np.pi, rings + 1)
    phi = 2 * np.pi * np.arange(sections) / sections
    vertices = radius * np.array([[math.sin(t) * math.cos(p), math.sin(t) * math.sin(p),
                                   math.cos(t)] for t in theta for p in phi])
    faces = []
    for r in range(rings):
        for s in range(sections):
            a, b = r * sections + s, r * sections + (s + 1) % sections
            faces += [[a, a + sections, b], [b, a + sections, b + sections]]
    return vertices, np.array(faces)


def matrix_to_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) w, x, y, z of a rotation matrix (the order viser and three.js
    take), w >= 0."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def xyzw_to_wxyz(quat_xyzw: np.ndarray | list[float]) -> np.ndarray:
    """The contract's x, y, z, w order as viser's w, x, y, z."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    return np.array([w, x, y, z])


class ArmScene:
    """The UR5e's shapes and their poses in ``base_link`` for any joint vector."""

    def __init__(self, urdf_path: Path | None = None) -> None:
        self.kinematics = UR5eKinematics(urdf_path)
        self.visuals = read_visuals(urdf_path)
        if not self.visuals:
            raise ValueError("the URDF has no <visual> shapes to draw")
        self.links: tuple[str, ...] = tuple(dict.fromkeys(v.link for v in self.visuals))

    def link_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each drawn link's (position (3,), wxyz (4,)) in ``base_link`` at ``q`` (6,) rad."""
        placements = self.kinematics.frame_placements(q, self.links)
        return {link: (p, matrix_to_wxyz(r)) for link, (p, r) in zip(self.links, placements,
                                                                      strict=True)}

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """tool0's (position (3,), wxyz (4,)) in ``base_link`` at ``q``."""
        (p, r), = self.kinematics.frame_placements(q, (TOOL_FRAME,))
        return p, matrix_to_wxyz(r)

    def world_vertices(self, q: np.ndarray) -> list[np.ndarray]:
        """Every shape's vertices (V, 3) in ``base_link`` at ``q``: what a test or a bounding
        box needs without a renderer."""
        poses = self.kinematics.frame_placements(q, self.links)
        by_link = dict(zip(self.links, poses, strict=True))
        out = []
        for visual in self.visuals:
            p, r = by_link[visual.link]
            vertices, _ = shape_mesh(visual)
            out.append(vertices.astype(np.float64) @ r.T + p)
        return out
