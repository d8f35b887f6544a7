"""examples/grasp_client.py against a real serve node running the shipped policy.

Over real DDS in the test's own domain: the client draws top-down and side grasp poses,
gets one result for each and prints a tally per approach; exit code 0. The shipped policy
(the any-pose recipe) reaches them on the kinematic arm from the initial pose.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED

EXAMPLE = Path(__file__).parents[2] / "examples" / "grasp_client.py"


@pytest.mark.ros
def test_the_grasp_client_gets_a_result_for_every_pose(ros_domain: int, node_processes,
                                                       tmp_path: Path) -> None:
    ns = f"/grasp_test_{os.getpid()}_{ros_domain}"  # no other test session's arm meets ours
    serve = node_processes.start("pccl_agent.apps.serve", "--arm", "sim", "--arm-mode",
                                 "kinematic", "--max-steps", "40", "--reset-each-goal",
                                 "--log-dir", str(tmp_path),
                                 "--namespace", ns)
    client = subprocess.run(
        [sys.executable, str(EXAMPLE), "--count", "2", "--timeout", "30",
         "--discovery-timeout", "60", "--namespace", ns],
        capture_output=True, text=True, timeout=150)
    assert client.returncode == 0, client.stdout + client.stderr
    for name in ("top-down 1", "top-down 2", "side 1", "side 2"):
        assert name in client.stdout
    assert "top-down: " in client.stdout and "side: " in client.stdout
    assert client.stdout.count(" of 2 reached") == 2, client.stdout
    assert "top-down: 2 of 2 reached" in client.stdout, client.stdout
    assert "side: 2 of 2 reached" in client.stdout, client.stdout
    serve.terminate()  # SIGTERM ends serve as Ctrl-C would
    assert serve.wait(timeout=30) == EXIT_INTERRUPTED
