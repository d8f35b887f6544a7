"""A stand-in for the Python that runs a grid's commands, for tests of the schedulers.

It answers the real ``scheduler.commands_for`` command lines in a fraction of a second:
``train`` writes a checkpoint, a replay folder and its summary (naming its run folder, as
the real one does), or dies as the run folder's ``behave`` file says (``die-once``,
``die-always``: SIGKILL after the checkpoint; ``fail``: exit 3); ``evaluate`` writes its
JSON. Not a test module: the tests import it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

FAKE_PYTHON = f"""#!{sys.executable}
import json, os, signal, sys
from pathlib import Path
module, args = sys.argv[2], sys.argv[3:]
def value(flag):
    return args[args.index(flag) + 1] if flag in args else None
if module == "pccl_agent.apps.train":
    run = Path(value("--run-dir") or value("--resume"))
    run.mkdir(parents=True, exist_ok=True)
    behave = run / "behave"
    mode = behave.read_text().strip() if behave.exists() else ""
    (run / "checkpoint.pt").write_text("epoch 1")
    (run / "replay").mkdir(exist_ok=True)
    if mode == "die-once":
        behave.unlink()
        os.kill(os.getpid(), signal.SIGKILL)
    if mode == "die-always":
        os.kill(os.getpid(), signal.SIGKILL)
    if mode == "fail":
        sys.exit(3)
    (run / "summary.json").write_text(json.dumps({{"final_eval_success": 0.5,
                                                  "run_dir": str(run)}}))
else:
    Path(value("--json")).write_text(json.dumps({{"episodes": int(value("--episodes"))}}))
"""


def install_fake_python(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Make ``scheduler.commands_for`` (and so every backend) start the stand-in
    interpreter instead of this Python, for the rest of the test."""
    path = tmp_path / "fake-python"
    path.write_text(FAKE_PYTHON)
    path.chmod(0o755)
    monkeypatch.setattr(sys, "executable", str(path))
    return path
