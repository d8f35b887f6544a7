"""The viewer's web page: the arm, the goal and tool frames, epsilon and the reach results,
drawn with viser. ROS-free, so live topics and a recording's playback feed the same page.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

import numpy as np

from pccl_sim_bridge.viewer.scene import ArmScene, shape_mesh, xyzw_to_wxyz

RESULTS_SHOWN = 6
"""Reach results listed on the page, newest first."""
CAMERA_POSITION = (1.0, -0.95, 0.8)
CAMERA_LOOK_AT = (0.0, 0.0, 0.3)


def _rgb(rgba: tuple[float, ...]) -> tuple[int, int, int]:
    return tuple(round(255 * c) for c in rgba[:3])


def format_result(level: int, message: str, values: dict[str, str]) -> str:
    """One reach result as a line of the page: outcome, steps and the final errors."""
    mark = {0: "OK", 1: "WARN", 2: "ERROR"}.get(int(level), str(level))
    parts = [f"**{mark}** {values.get('outcome', '')}".rstrip()]
    if values.get("steps"):
        parts.append(f"{values['steps']} steps")
    try:
        pos = float(values.get("position_error_m", "nan"))
        orient = float(values.get("orientation_error_rad", "nan"))
        if np.isfinite(pos):
            parts.append(f"{100 * pos:.1f} cm / {orient:.3f} rad")
    except ValueError:
        pass
    if values.get("epsilon"):
        parts.append(f"eps {float(values['epsilon']):g}")
    return ", ".join(parts) + (f" ({message})" if message and mark != "OK" else "")


class ArmDisplay:
    """What the page shows, updated by whoever has news (a ROS callback, a playback loop).

    Every method may be called from any thread: one lock keeps a page update whole.
    """

    def __init__(self, server: Any, scene: ArmScene, title: str) -> None:
        self.server = server
        self.scene = scene
        self._lock = threading.Lock()
        self._results: deque[str] = deque(maxlen=RESULTS_SHOWN)
        self.joint_updates = 0
        s = server.scene
        s.set_up_direction("+z")
        s.configure_environment_map(None)  # plain lights: no image to fetch, true colours
        s.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255),
                               ground_color=(120, 115, 110), intensity=2.2)
        s.add_grid("/table", width=2.0, height=2.0, cell_size=0.1, section_size=0.5,
                   plane_color=(235, 232, 226), plane_opacity=1.0, position=(0, 0, -0.001))
        s.add_frame("/base_link", axes_length=0.12, axes_radius=0.004)
        # One frame per link, moved by FK; its shapes are children fixed in the link's frame.
        # Hidden until the first joint state: no pose is drawn that the arm did not report.
        self._link_frames = {link: s.add_frame(f"/arm/{link}", show_axes=False, visible=False)
                             for link in scene.links}
        for i, visual in enumerate(scene.visuals):
            vertices, faces = shape_mesh(visual)
            s.add_mesh_simple(f"/arm/{visual.link}/shape_{i}", vertices, faces,
                              color=_rgb(visual.rgba))
        self._tool = s.add_frame("/tool0", axes_length=0.08, axes_radius=0.005, visible=False)
        self._goal = s.add_frame("/goal", axes_length=0.14, axes_radius=0.007,
                                 origin_radius=0.025, origin_color=(255, 200, 30),
                                 visible=False)
        gui = server.gui
        gui.add_markdown(f"**{title}**")
        self._status = gui.add_markdown("waiting for `joint_states`")
        self._epsilon = gui.add_markdown("epsilon: -")
        self._errors = gui.add_markdown("")
        self._result_list = gui.add_markdown("reach results: none yet")

        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT

    def show_joints(self, q: np.ndarray, tool_xyz_xyzw: tuple[Any, Any] | None = None,
                    stamp_s: float | None = None) -> None:
        """The arm at joint angles ``q`` (6,) rad; the tool frame at the arm's own tool pose
        message when given, else at the FK of ``q``."""
        poses = self.scene.link_poses(q)
        if tool_xyz_xyzw is None:
            tool_p, tool_q = self.scene.tool_pose(q)
        else:
            tool_p, tool_q = np.asarray(tool_xyz_xyzw[0]), xyzw_to_wxyz(tool_xyz_xyzw[1])
        with self._lock, self.server.atomic():
            for link, (p, wxyz) in poses.items():
                frame = self._link_frames[link]
                frame.position, frame.wxyz = p, wxyz
                frame.visible = True
            self._tool.position, self._tool.wxyz = tool_p, tool_q
            self._tool.visible = True
            self.joint_updates += 1
            when = "" if stamp_s is None else f" at t = {stamp_s:.2f} s"
            self._status.content = (f"joints (deg){when}: "
                                    + ", ".join(f"{np.degrees(v):.1f}" for v in q))
            self._goal_errors(tool_p)

    def show_goal(self, position: Any, quat_xyzw: Any) -> None:
        with self._lock:
            self._goal.position = np.asarray(position, dtype=np.float64)
            self._goal.wxyz = xyzw_to_wxyz(quat_xyzw)
            self._goal.visible = True
            self._goal_errors(self._tool.position if self._tool.visible else None)

    def hide_goal(self) -> None:
        with self._lock:
            self._goal.visible = False
            self._errors.content = ""

    def show_epsilon(self, value: float | None) -> None:
        with self._lock:
            self._epsilon.content = "epsilon: -" if value is None else f"epsilon: **{value:g}**"

    def show_result(self, level: int, message: str, values: dict[str, str]) -> None:
        with self._lock:
            self._results.appendleft(format_result(level, message, values))
            self._show_results()

    def set_results(self, lines: list[str]) -> None:
        """Replace the list (playback: the results up to the slider's time, newest first)."""
        with self._lock:
            self._results = deque(lines[:RESULTS_SHOWN], maxlen=RESULTS_SHOWN)
            self._show_results()

    def _show_results(self) -> None:
        self._result_list.content = ("reach results (newest first):\n\n" + "\n\n".join(
            f"- {line}" for line in self._results)) if self._results else \
            "reach results: none yet"

    def _goal_errors(self, tool_p: Any) -> None:
        if tool_p is None or not self._goal.visible:
            return
        distance = float(np.linalg.norm(np.asarray(tool_p) - np.asarray(self._goal.position)))
        self._errors.content = f"tool to goal: {100 * distance:.1f} cm"
