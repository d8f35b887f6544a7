"""Atomic, code-free checkpoints.

Written as tmp file -> fsync -> rename, so a crash leaves the old checkpoint or the new
one, never half of one. Loaded with ``torch.load(weights_only=True)``: a checkpoint holds
tensors and plain values only, and a crafted pickle cannot run code.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

FORMAT = "pccl-checkpoint-v1"


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, truncated, corrupted or not ours."""


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends, then hand them to their handlers.

    A Ctrl-C or `kill` in the middle of torch.save made its zip writer fail with a
    RuntimeError that hid the interrupt (exit 1 with a traceback instead of a clean stop).
    Python runs signal handlers in the main thread, so the handlers are swapped for ones
    that only take note, whichever thread the kernel delivered the signal to. Signals
    handled outside Python (or when not on the main thread) are left as they are.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    swapped = {sig: handler for sig, handler in previous.items() if callable(handler)}
    for sig in swapped:
        signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in swapped.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(pending):
            swapped[signum](signum, None)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically; an interrupt waits until it is written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with interrupts_deferred():
        with tmp.open("wb") as fh:
            torch.save({"format": FORMAT, **payload}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint safely; raises CheckpointError with the reason."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign files
        raise CheckpointError(f"{path} is not a loadable checkpoint ({type(exc).__name__}: "
                              f"{exc}); it may be truncated, corrupted or unsafe") from exc
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a {FORMAT} file")
    return state
