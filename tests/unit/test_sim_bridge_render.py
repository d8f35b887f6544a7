"""pccl_sim_bridge.render: offscreen pictures of the UR5e with the goal marked; the markers
never overflow the scene, a missing GL context is one clear RuntimeError, and the same
joints and goal give the same picture."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_sim_bridge import render
from pccl_sim_bridge.kinematics import UR5eKinematics

Q0 = np.asarray(PAPER_INITIAL_POSE)
GOAL = np.array([0.3, 0.3, 0.4, 0.0, 0.0, 0.0, 1.0])


def test_the_quaternion_matrix_is_xyzw_ordered() -> None:
    np.testing.assert_allclose(render._quat_xyzw_to_matrix(np.array([0, 0, 0, 1.0])),
                               np.eye(3), atol=1e-15)
    s = np.sqrt(0.5)
    about_z = render._quat_xyzw_to_matrix(np.array([0, 0, s, s]))  # +90 deg about z
    np.testing.assert_allclose(about_z, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    tool = UR5eKinematics().fk(Q0 + 0.3)
    np.testing.assert_allclose(render._quat_xyzw_to_matrix(tool.quat_xyzw), tool.rotation,
                               atol=1e-12)


def test_markers_stop_at_the_scenes_capacity() -> None:
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    scene = mujoco.MjvScene(model, maxgeom=4)
    render._add_sphere(scene, np.zeros(3), 0.02, (1, 1, 0, 1))
    render._add_triad(scene, np.zeros(3), np.eye(3), 0.1, 0.01, 1.0)
    assert scene.ngeom == 4
    render._add_triad(scene, np.zeros(3), np.eye(3), 0.1, 0.01, 1.0)  # full: nothing added
    render._add_sphere(scene, np.zeros(3), 0.02, (1, 1, 0, 1))
    assert scene.ngeom == 4
    x_axis = scene.geoms[1]
    assert x_axis.rgba[0] == 1.0 and x_axis.rgba[1] == 0.0 and x_axis.rgba[2] == 0.0


def test_no_gl_context_is_a_runtime_error_naming_mujoco_gl(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    def no_context(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(render.mujoco, "Renderer", no_context)
    with pytest.raises(RuntimeError, match=r"no OpenGL context .*gladLoadGL.*MUJOCO_GL"):
        render.render_arm(Q0[None], GOAL, 32, 24)


def test_one_picture_per_joint_set_and_the_same_picture_again() -> None:
    joints = np.stack([Q0, Q0 + 0.4, Q0])
    images = render.render_arm(joints, GOAL, 80, 60)
    assert len(images) == 3
    assert all(im.shape == (60, 80, 3) and im.dtype == np.uint8 for im in images)
    np.testing.assert_array_equal(images[0], images[2])  # deterministic
    assert np.abs(images[0].astype(int) - images[1].astype(int)).sum() > 0  # the arm moved
    (again,) = render.render_arm(Q0[None], GOAL, 80, 60)
    np.testing.assert_array_equal(again, images[0])
    (turned,) = render.render_arm(Q0[None], np.array([0.3, 0.3, 0.4, 1.0, 0.0, 0.0, 0.0]),
                                  80, 60)
    assert np.abs(turned.astype(int) - images[0].astype(int)).sum() > 0  # the goal triad


def test_a_picture_larger_than_the_models_default_buffer() -> None:
    (image,) = render.render_arm(Q0[None], GOAL, 700, 500)
    assert image.shape == (500, 700, 3) and image.std() > 0
