"""Atomic, code-free checkpoints.

Written as tmp file -> fsync -> rename, so a crash leaves the old checkpoint or the new
one, never half of one. Loaded with ``torch.load(weights_only=True)``: a checkpoint holds
tensors and plain values only, and a crafted pickle cannot run code.
"""

from __future__ import annotations

import pickle
import signal
import threading
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

from pccl_agent.replay.buffer import atomic_torch_save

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
    with interrupts_deferred():
        atomic_torch_save(Path(path), {"format": FORMAT, **payload})


ZIP_MAGIC = b"PK\x03\x04"
"""How every file ``torch.save`` writes begins (a zip archive; the legacy pickle format is
never written here, so it is refused unread)."""


def _what_it_is(path: Path) -> str:
    """A few words on a file that is no torch archive, so the user sees what they passed."""
    with path.open("rb") as fh:
        head = fh.read(256)
    if not head:
        return "an empty file"
    if head.startswith(ZIP_MAGIC):
        return "a zip archive with no end (truncated, e.g. by a copy that did not finish)"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary data (random bytes, or a format other than torch.save's)"
    first = " ".join(text.splitlines()[0].split()) if text.strip() else ""
    return f"a text file (it starts '{first[:30]}')" if first else "a text file"


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint so that a foreign or crafted file can run no code and says what it is.

    Only ``torch.load(weights_only=True)`` reads it, and only once the file is a complete
    zip archive (what ``torch.save`` writes); torch's own messages are not passed on (one
    of them advises ``weights_only=False``, which would run a crafted pickle's code).

    Args:
        path: the checkpoint file.

    Returns:
        The checkpoint's payload, ``format`` included.

    Raises:
        CheckpointError: one line naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        complete = zipfile.is_zipfile(path)
        what = "" if complete else _what_it_is(path)
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read the checkpoint: "
                              f"{exc.strerror or type(exc).__name__}") from exc
    if not complete:
        raise CheckpointError(f"{path} is not a checkpoint: expected a torch archive, found "
                              f"{what}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(f"{path} is refused: it holds Python objects besides tensors "
                              "and plain values, and loading those could run code (not a "
                              f"{FORMAT} file)") from exc
    except Exception as exc:  # torch raises many types for damaged archives
        raise CheckpointError(f"{path} is not a loadable checkpoint: the archive is damaged "
                              f"or not torch's ({type(exc).__name__})") from exc
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is a torch file but not a {FORMAT} checkpoint")
    return state
