"""load_checkpoint: what is not a whole checkpoint of ours is refused with one line that says
what the file is, and torch's own text (which advises weights_only=False) is never passed on."""

from __future__ import annotations

import datetime
import pickle
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from pccl_agent.training.checkpoint import (
    FORMAT,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)


def _random_bytes(path: Path) -> None:
    path.write_bytes(bytes(range(256)) * 16)


def _truncated(path: Path) -> None:
    save_checkpoint(path, {"weights": torch.arange(10_000, dtype=torch.float32)})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _yaml_renamed(path: Path) -> None:
    path.write_text("train:\n  epochs: 3\n")


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _python_objects(path: Path) -> None:
    torch.save({"format": FORMAT, "when": datetime.date(2026, 1, 1)}, path)


def _raw_pickle(path: Path) -> None:
    path.write_bytes(pickle.dumps({"format": FORMAT}))


def _foreign_torch_file(path: Path) -> None:
    torch.save({"state_dict": {"w": torch.zeros(2)}}, path)


BAD: dict[str, tuple[Callable[[Path], None], str]] = {
    "random bytes": (_random_bytes, "found binary data"),
    "truncated": (_truncated, "zip archive with no end (truncated"),
    "yaml renamed .pt": (_yaml_renamed, "found a text file (it starts 'train:')"),
    "empty": (_empty, "found an empty file"),
    "python objects": (_python_objects, "holds Python objects besides tensors"),
    "raw pickle": (_raw_pickle, "found binary data"),
    "another program's torch file": (_foreign_torch_file, f"not a {FORMAT} checkpoint"),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_a_bad_file_is_one_line_saying_what_it_is(kind: str, tmp_path: Path) -> None:
    make, expected = BAD[kind]
    path = tmp_path / "checkpoint.pt"
    make(path)
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and expected in message, message
    assert "weights_only=False" not in message and "Re-running" not in message, message


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"no checkpoint at .*nowhere\.pt"):
        load_checkpoint(tmp_path / "nowhere.pt")


def test_a_whole_checkpoint_loads(tmp_path: Path) -> None:
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"epoch": 3, "weights": torch.ones(4)})
    state = load_checkpoint(path)
    assert state["format"] == FORMAT and state["epoch"] == 3
    assert torch.equal(state["weights"], torch.ones(4))
