"""The viewer as a user sees it: the real sim_node and the viewer over DDS, the page in a
headless Chromium (Debian's, which ``make test`` installs), the arm drawn and moving when a
command moves it, and nothing published by the viewer.

Every wait is bounded; ``node_processes`` ends both processes and the browser is closed in
a ``finally``. Pixels are judged only in the middle of the canvas, away from the page's
control panel (right) and its notices (top left).
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from sensor_msgs.msg import JointState

from pccl_msgs_py.contract import JOINT_INCREMENT_TOPIC, JOINT_NAMES
from pccl_msgs_py.conversions import increment_msg, ns_to_stamp
from pccl_msgs_py.qos import LOCKSTEP_QOS
from pccl_msgs_py.spinning import make_executor, spin_until

pytestmark = pytest.mark.ros

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1000, "height": 700}
START_TIMEOUT_S = 30.0
PAGE_TIMEOUT_S = 40.0
ROS_ONLY_PUBLISHERS = {"/rosout", "/parameter_events"}  # every rclpy node has these
CONTRACT_SUBSCRIPTIONS = {"/joint_states", "/pccl/ee_pose", "/pccl/goal", "/pccl/epsilon",
                          "/pccl/reach_result"}


def endpoints(node, kind: str) -> set[str]:
    """The topics the viewer node subscribes to or publishes, as this node sees them now."""
    if "viewer" not in node.get_node_names():
        return set()
    get = (node.get_subscriber_names_and_types_by_node if kind == "subscriber"
           else node.get_publisher_names_and_types_by_node)
    return {name for name, _ in get("viewer", "/")}


def arm_pixels(png: bytes) -> np.ndarray:
    """The middle band of a screenshot (RGB, H x W x 3): where the arm stands."""
    from io import BytesIO

    from PIL import Image

    image = np.asarray(Image.open(BytesIO(png)).convert("RGB")).astype(np.int16)
    h, w, _ = image.shape
    return image[int(0.05 * h):int(0.95 * h), int(0.33 * w):int(0.64 * w)]


def housing_mask(band: np.ndarray) -> np.ndarray:
    """Pixels of the blue joint housings (the URDF's 0.47 0.64 0.80, lit): blue well above
    red, unlike the grey table, the white background and the grid lines."""
    r, g, b = band[..., 0], band[..., 1], band[..., 2]
    return (b - r > 40) & (b > 90) & (g > r)


def read_lines(proc: subprocess.Popen, lines: queue.Queue) -> None:
    for line in proc.stdout:
        lines.put(line)


def wait_for_address(proc: subprocess.Popen, lines: queue.Queue) -> str:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            assert proc.poll() is None, f"viewer exited with {proc.returncode}"
            continue
        found = re.search(r"viewer: open (http://\S+)", line)
        if found:
            return found.group(1)
    raise AssertionError(f"the viewer printed no address in {START_TIMEOUT_S} s")


def test_the_page_draws_the_arm_and_follows_a_command(ros_domain: int, node_processes,
                                                      tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    assert os.access(CHROMIUM, os.X_OK), (
        f"no chromium at {CHROMIUM}: `make test` installs Debian's (apt-get install chromium)")
    sim = node_processes.start("pccl_sim_bridge.sim_node", "--ros-args", "-p",
                               "mode:=kinematic", "-p", "idle_publish_hz:=10.0")
    viewer = node_processes.start("pccl_sim_bridge.viewer.app", "--port", "0")
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=read_lines, args=(viewer, lines), daemon=True).start()
    url = wait_for_address(viewer, lines)

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("viewer_test_commander", context=context)
    executor = make_executor(node, context=context)
    commands = node.create_publisher(JointState, JOINT_INCREMENT_TOPIC, LOCKSTEP_QOS)
    browser = None
    try:
        assert spin_until(executor, lambda: commands.get_subscription_count() >= 1,
                          START_TIMEOUT_S), "sim_node never subscribed to the commands"
        # A node's endpoints are discovered after the node itself: wait for all five.
        assert spin_until(executor, lambda: endpoints(
            node, "subscriber") >= CONTRACT_SUBSCRIPTIONS, START_TIMEOUT_S), (
            f"the viewer's subscriptions: {endpoints(node, 'subscriber')}")
        published = endpoints(node, "publisher")
        assert published <= ROS_ONLY_PUBLISHERS, f"the viewer publishes {published}"

        playwright = sync_playwright().start()
        try:
            browser = playwright.chromium.launch_persistent_context(
                str(tmp_path / "chromium-profile"), executable_path=CHROMIUM, headless=True,
                args=CHROMIUM_FLAGS, viewport=VIEWPORT)
            page = browser.pages[0] if browser.pages else browser.new_page()
            page.goto(url, timeout=PAGE_TIMEOUT_S * 1000)
            canvas = page.wait_for_selector("canvas", timeout=PAGE_TIMEOUT_S * 1000)
            assert canvas is not None
            page.get_by_text("joints (deg)").first.wait_for(timeout=PAGE_TIMEOUT_S * 1000)
            shot = settled_screenshot(page)
            (tmp_path / "before.png").write_bytes(shot)  # kept for a failure's post-mortem
            before = arm_pixels(shot)
            assert before.std() > 10, "the canvas is blank"
            drawn = housing_mask(before)
            assert drawn.mean() > 0.004, f"no arm drawn: {drawn.mean():.4f} housing pixels"

            # Swing shoulder_pan by 1.5 rad in three commands (each under the per-step cap).
            first_status = page.get_by_text("joints (deg)").first.inner_text()
            for k in range(3):
                increment = np.zeros(len(JOINT_NAMES))
                increment[0] = 0.5
                commands.publish(increment_msg(increment, ns_to_stamp(time.time_ns() + k)))
                spin_until(executor, lambda: False, 0.05)
            deadline = time.monotonic() + PAGE_TIMEOUT_S
            while time.monotonic() < deadline:
                status = page.get_by_text("joints (deg)").first.inner_text()
                if status != first_status and _pan_deg(status) > _pan_deg(first_status) + 80:
                    break
                time.sleep(0.2)
            else:
                raise AssertionError(f"the page never showed the move: {status!r}")
            shot = settled_screenshot(page)
            (tmp_path / "after.png").write_bytes(shot)
            after = arm_pixels(shot)
        finally:
            if browser is not None:
                browser.close()
            playwright.stop()
        region = housing_mask(before) | housing_mask(after)
        changed = np.abs(after - before).max(axis=-1) > 40
        print(f"housing pixels {housing_mask(before).mean():.4f} -> "
              f"{housing_mask(after).mean():.4f}; changed {changed[region].mean():.2f}")
        assert changed[region].mean() > 0.3, (
            f"the arm did not move on the page: {changed[region].mean():.2f} of its pixels "
            "changed")
        assert housing_mask(after).mean() > 0.004, "the arm vanished after the move"
        # Seconds later, every endpoint is long discovered: on the contract topics the only
        # publishers are the sim's and this test's.
        assert endpoints(node, "publisher") <= ROS_ONLY_PUBLISHERS
        assert [node.count_publishers(t) for t in ("/pccl/goal", "/pccl/epsilon",
                                                    "/pccl/reach_result",
                                                    "/pccl/joint_increment")] == [0, 0, 0, 1]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        assert sim.poll() is None, "sim_node died during the test"


def _pan_deg(status: str) -> float:
    """shoulder_pan in degrees from the page's 'joints (deg): a, b, ...' line."""
    return float(status.split(":", 1)[1].split(",")[0])


def settled_screenshot(page, wait_s: float = 0.6, tries: int = 20) -> bytes:
    """A screenshot once two in a row agree (the software renderer has caught up)."""
    previous = page.screenshot()
    for _ in range(tries):
        time.sleep(wait_s)
        current = page.screenshot()
        if np.abs(arm_pixels(current) - arm_pixels(previous)).max() <= 8:
            return current
        previous = current
    return previous
