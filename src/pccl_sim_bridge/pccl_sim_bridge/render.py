"""Offscreen MuJoCo pictures of the UR5e at given joint angles, with a goal marker.

The simulator's model drawn headless: ``MUJOCO_GL`` defaults to ``egl`` (Mesa's EGL works
without a display or GPU; on Debian/Ubuntu ``libegl1 libegl-mesa0``); set ``MUJOCO_GL=osmesa``
or ``glfw`` for another backend. The agent reaches this module only through its in-process
transport.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported anywhere

import mujoco
import numpy as np

from pccl_sim_bridge.kinematics import UR5eKinematics
from pccl_sim_bridge.sim_config import SimConfig
from pccl_sim_bridge.simulator import build_model

TABLE_RGBA = (0.55, 0.52, 0.47, 1.0)


def _quat_xyzw_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion given x, y, z, w (MuJoCo wants w first)."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray([quat_xyzw[3], *quat_xyzw[:3]], dtype=np.float64))
    return out.reshape(3, 3)


def _add_triad(scene: mujoco.MjvScene, position: np.ndarray, rotation: np.ndarray,
               length: float, radius: float, alpha: float) -> None:
    """RGB capsules along the x, y, z columns of ``rotation``, from ``position``."""
    for axis in range(3):
        if scene.ngeom >= scene.maxgeom:
            return
        rgba = np.zeros(4, dtype=np.float32)
        rgba[axis], rgba[3] = 1.0, alpha
        end = position + length * rotation[:, axis]
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, position, end)
        scene.ngeom += 1


def _add_sphere(scene: mujoco.MjvScene, position: np.ndarray, radius: float,
                rgba: tuple[float, ...]) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                        np.array([radius, 0, 0]), position, np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def render_arm(joint_sets: np.ndarray, goal7: np.ndarray, width: int, height: int
               ) -> list[np.ndarray]:
    """RGB images (height, width, 3) of the arm at each row of ``joint_sets`` (N, 6).

    The goal ``goal7`` (position + quat xyzw) is a sphere with an RGB axis triad, the tool's
    own frame a smaller triad. Raises RuntimeError when no OpenGL context can be made.
    """
    model = build_model(SimConfig(mode="kinematic"))  # the arm keeps the URDF's colours
    model.geom_rgba[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")] = TABLE_RGBA
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    kinematics = UR5eKinematics()
    goal_rot = _quat_xyzw_to_matrix(goal7[3:])
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.0, 0.0, 0.5)
    camera.distance, camera.azimuth, camera.elevation = 1.9, 140.0, -20.0
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # MuJoCo raises plain exceptions when no GL context exists
        raise RuntimeError(
            f"no OpenGL context for offscreen rendering ({exc}); set MUJOCO_GL=egl (or "
            f"osmesa) before mujoco is first imported (now: "
            f"{os.environ.get('MUJOCO_GL', 'unset')})") from exc
    images = []
    with renderer:
        for joints in np.asarray(joint_sets, dtype=np.float64):
            data.qpos[:6] = joints
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            scene = renderer.scene
            _add_sphere(scene, goal7[:3], 0.025, (1.0, 0.85, 0.1, 0.6))
            _add_triad(scene, goal7[:3], goal_rot, 0.12, 0.007, 0.9)
            tool = kinematics.fk(joints)
            _add_triad(scene, tool.position, tool.rotation, 0.08, 0.005, 0.6)
            images.append(renderer.render().copy())
    return images
