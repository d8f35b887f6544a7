"""A Ray cluster for the end-to-end tests that need one, started and ended by the tests.

Loaded by the root conftest as a plugin (``pytest_plugins``), so before any test module
imports Ray: a plugin module, not a conftest.py of its own folder, because the tests import
the root conftest by name (``from conftest import next_domain_id``) and a second conftest.py
would shadow it.

``ray start --head --block`` in a session of its own: the head and its workers are this
fixture's processes only, ended by signalling that session (never ``ray stop``, which
would end every Ray on the machine). A short temp dir keeps Ray's socket paths legal.
``LOOPBACK_RAY`` keeps the head, its workers and the tests' driver on 127.0.0.1 (Ray
otherwise advertises the machine's network address, even for ``--node-ip-address
127.0.0.1``) and without the token a shared ``~/.ray/auth_token`` would have to match.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

LOOPBACK_RAY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "disabled"}
# Ray reads these when it is first imported, which a test module may do at collection: set
# here, when pytest starts. They change nothing but Ray.
os.environ.update(LOOPBACK_RAY)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head() -> Iterator[str]:
    """The address ('127.0.0.1:PORT') of a 2-CPU Ray head on this machine, for one test
    module: no idle Ray is left beside the timing-sensitive tests of other modules."""
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="r", dir="/tmp")
    log = Path(temp) / "head.log"
    ray = Path(sys.executable).parent / "ray"
    with log.open("w") as out:
        head = subprocess.Popen(
            [str(ray), "start", "--head", "--block", "--num-cpus", "2",
             "--node-ip-address", "127.0.0.1", "--port", str(port), "--temp-dir", temp,
             "--include-dashboard", "false", "--disable-usage-stats"],
            stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            assert head.poll() is None, f"ray start failed:\n{log.read_text()}"
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, f"no Ray head:\n{log.read_text()}"
                time.sleep(0.3)
        yield address
    finally:
        import ray as ray_module

        ray_module.shutdown()
        for sig in (signal.SIGTERM, signal.SIGKILL):  # then whatever did not stop
            try:
                os.killpg(head.pid, sig)
            except ProcessLookupError:
                break
            with contextlib.suppress(subprocess.TimeoutExpired):
                head.wait(5)  # a drained head takes ~20 s more: not worth it
        shutil.rmtree(temp, ignore_errors=True)  # the head's sessions and logs
