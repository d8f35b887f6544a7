"""The ``viewer`` command (``pccl_sim_bridge.viewer.app``): ``--bag`` serves the page of a
recording at the address it prints and ends with 130 on SIGINT; what is no recording, a bad
port or an unknown host is one line and exit code 2. (The page in a browser, live beside a
sim_node: tests/ros/test_viewer_node.py.)"""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from pccl_msgs_py.bags import BagWriter
from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_USAGE
from pccl_sim_bridge.viewer import app as viewer_app

START_TIMEOUT_S = 30.0


def test_playback_serves_the_page_at_the_printed_address(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "rec") as w:
        for k in range(5):
            w.joint_state(k * 10**8, np.full(6, 0.1 * k))
    proc = subprocess.Popen([sys.executable, "-m", "pccl_sim_bridge.viewer.app", "--bag",
                             str(tmp_path / "rec"), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout],
                     daemon=True).start()
    try:
        deadline, url = time.monotonic() + START_TIMEOUT_S, None
        while url is None and time.monotonic() < deadline:
            try:
                found = re.search(r"viewer: open (http://\S+) in a browser \(playing ",
                                  lines.get(timeout=0.5))
                url = found and found.group(1)
            except queue.Empty:
                assert proc.poll() is None, proc.stderr.read()
        assert url, "no address printed"
        with urllib.request.urlopen(url, timeout=10) as page:  # loopback only
            assert page.status == 200 and b"<html" in page.read().lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == EXIT_INTERRUPTED
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "missing", "no such file or folder"),
    (lambda d: (d / "notes.mcap").write_text("hello") and d / "notes.mcap",
     "is not an MCAP file"),
    (lambda d: (d / "run").mkdir() or d / "run", "is not a rosbag2 folder"),
])
def test_viewer_refuses_what_is_no_recording(tmp_path: Path, make, words: str,
                                            capsys: pytest.CaptureFixture) -> None:
    path = make(tmp_path)
    assert viewer_app.main(["--bag", str(path)]) == EXIT_USAGE
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("viewer: ") and words in lines[0]


def test_viewer_refuses_a_bad_port_speed_and_host(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:  # argparse's own exit for a bad value
        viewer_app.main(["--port", "70000"])
    assert exit_info.value.code == EXIT_USAGE
    assert "port must be in 0..65535, got 70000" in capsys.readouterr().err
    assert viewer_app.main(["--speed", "0"]) == EXIT_USAGE
    assert capsys.readouterr().err == "viewer: --speed must be in 0.05..20, got 0.0\n"
    assert viewer_app.main(["--host", "no.such.host.invalid"]) == EXIT_USAGE
    assert capsys.readouterr().err.startswith("viewer: --host no.such.host.invalid: ")
