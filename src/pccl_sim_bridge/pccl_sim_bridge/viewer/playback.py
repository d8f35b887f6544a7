"""A recording (``pccl_msgs_py.bags``) as a timeline the viewer plays at its own speed.

``Timeline`` answers "what did the arm, the goal, epsilon and the results look like at time
t" by bisection over the recorded stamps; ``play`` drives the page from it, with a slider to
jump anywhere, play/pause and a speed factor. ROS-free.
"""

from __future__ import annotations

import bisect
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pccl_msgs_py.bags import BagError, read_bag
from pccl_msgs_py.contract import (
    EE_POSE_TOPIC,
    EPSILON_TOPIC,
    GOAL_TOPIC,
    JOINT_STATES_TOPIC,
    REACH_RESULT_TOPIC,
    order_by_name,
)
from pccl_sim_bridge.viewer.display import RESULTS_SHOWN, ArmDisplay, format_result

FRAME_S = 1 / 30
"""Playback's redraw period: 30 pictures a second."""


@dataclass
class Track:
    """One topic's values in time order: ``times`` (s from the bag's start) and ``values``."""

    times: list[float] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)

    def at(self, t: float) -> Any:
        """The last value at or before ``t``, or None before the first one."""
        i = bisect.bisect_right(self.times, t)
        return self.values[i - 1] if i else None

    def upto(self, t: float) -> list[Any]:
        return self.values[:bisect.bisect_right(self.times, t)]


class Timeline:
    """The contract topics of one recording, by time since its first message."""

    def __init__(self, path: str | Path) -> None:
        messages = list(read_bag(path))
        if not any(m.topic == JOINT_STATES_TOPIC for m in messages):
            raise BagError(f"{path} holds no joint_states: nothing to play")
        self.start_ns = min(m.t_ns for m in messages)
        self.duration_s = (max(m.t_ns for m in messages) - self.start_ns) / 1e9
        self.tracks: dict[str, Track] = {}
        for m in messages:
            value: Any = m.fields
            if m.topic == JOINT_STATES_TOPIC:
                value = order_by_name(m.fields["name"], m.fields["position"], "joint_states")
            elif m.topic in (EE_POSE_TOPIC, GOAL_TOPIC):
                value = (np.asarray(m.fields["position"]), np.asarray(m.fields["quat_xyzw"]))
            elif m.topic == EPSILON_TOPIC:
                value = m.fields["data"]
            elif m.topic == REACH_RESULT_TOPIC:
                value = format_result(m.fields["level"], m.fields["message"],
                                      m.fields["values"])
            track = self.tracks.setdefault(m.topic, Track())
            track.times.append((m.t_ns - self.start_ns) / 1e9)
            track.values.append(value)

    def at(self, topic: str, t: float) -> Any:
        track = self.tracks.get(topic)
        return None if track is None else track.at(t)

    def results_upto(self, t: float) -> list[str]:
        """The reach results up to ``t``, newest first (as many as the page lists)."""
        track = self.tracks.get(REACH_RESULT_TOPIC)
        return [] if track is None else track.upto(t)[::-1][:RESULTS_SHOWN]

    def count(self, topic: str) -> int:
        track = self.tracks.get(topic)
        return 0 if track is None else len(track.times)


def show_at(display: ArmDisplay, timeline: Timeline, t: float) -> None:
    """The page as the recording was at ``t`` seconds."""
    joints = timeline.at(JOINT_STATES_TOPIC, t)
    if joints is not None:
        display.show_joints(joints, timeline.at(EE_POSE_TOPIC, t), stamp_s=t)
    goal = timeline.at(GOAL_TOPIC, t)
    if goal is None:
        display.hide_goal()
    else:
        display.show_goal(*goal)
    display.show_epsilon(timeline.at(EPSILON_TOPIC, t))
    display.set_results(timeline.results_upto(t))


def play(display: ArmDisplay, timeline: Timeline, speed: float, loop: bool,
         should_stop: Any) -> None:
    """Play ``timeline`` on the page until ``should_stop()``: in real time times ``speed``,
    from the slider's position, which the user may drag at any time."""
    gui = display.server.gui
    slider = gui.add_slider("time (s)", min=0.0, max=max(timeline.duration_s, 0.01),
                            step=0.01, initial_value=0.0)
    playing = gui.add_checkbox("playing", initial_value=True)
    speed_box = gui.add_number("speed", initial_value=float(speed), min=0.05, max=20.0,
                               step=0.05)
    state = {"t": 0.0, "shown": 0.0, "dragged": False}

    @slider.on_update
    def _(event: Any) -> None:
        if slider.value != state["shown"]:  # the user moved it, not the loop below
            state["t"], state["dragged"] = float(slider.value), True

    show_at(display, timeline, 0.0)
    last = time.monotonic()
    while not should_stop():
        time.sleep(FRAME_S)
        now = time.monotonic()
        elapsed, last = now - last, now
        if state["dragged"]:
            state["dragged"] = False
        elif playing.value:
            t = state["t"] + elapsed * float(speed_box.value)
            if t > timeline.duration_s:
                t = 0.0 if loop else timeline.duration_s
                playing.value = loop
            state["t"] = t
            state["shown"] = round(t, 2)
            slider.value = state["shown"]
        else:
            continue
        show_at(display, timeline, state["t"])
