"""One training process per run folder: an exclusive advisory lock on ``<run>/train.lock``.

Two ``train`` processes on one folder (a second ``--resume`` while the first still runs, two
experiment runners over one grid) both append to ``metrics.csv``, overwrite each other's
checkpoints and race on the checkpoint's temporary file; this happened once here and
cost a run its learning curve. ``flock`` is released by the kernel when the holder dies,
even by SIGKILL, so a crashed run never leaves a stale lock behind.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK_NAME = "train.lock"


class RunFolderBusyError(RuntimeError):
    """Another process holds the run folder's lock."""


class RunFolderLock:
    """``with RunFolderLock(run_dir):`` holds the folder for this process, or raises
    RunFolderBusyError naming the holder's pid without waiting."""

    def __init__(self, run_dir: Path | str) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self._fd: int | None = None

    def __enter__(self) -> RunFolderLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunFolderBusyError(
                f"run folder {self.run_dir} is in use by another train process (pid "
                f"{holder}); wait for it to finish or stop it, then --resume") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
