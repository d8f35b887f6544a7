"""Uniform ring replay buffer over named fields, preallocated numpy, ROS-free.

Each field is one preallocated array of shape ``(capacity, *field_shape)``. Memory comes
from ``np.empty``: on Linux the pages are committed lazily, on first write, so a
5e6-transition buffer costs address space at construction and real memory only as it fills.
When full, it costs ``nbytes_for(capacity, fields)`` bytes: with the paper's float32 layout
``obs (19,), action (6,), reward (), next_obs (19,), done ()`` that is 46 floats = 184 B per
transition, 920 MB (0.86 GiB) for 5e6 transitions (the paper's 3000 x 10 x 100 protocol
writes at most 3e6: 552 MB).

Nothing corrupt gets in: names, shapes and finiteness (NaN/inf) are checked before any
write, so a rejected call leaves the buffer untouched.

On disk (``ReplayFolder``) the buffer is a folder of append-only segments: each checkpoint
writes only the transitions added since the previous one (10 epochs of the paper's protocol:
10,000 transitions, ~2.2 MB, ~20 ms), never the whole buffer again, so persisting it with
every checkpoint costs next to nothing, and the folder never holds more than the buffer
does plus two segments.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

FieldSpec = Mapping[str, tuple[int, ...] | int]


def _normalize_fields(fields: FieldSpec) -> dict[str, tuple[int, ...]]:
    if not fields:
        raise ValueError("ReplayBuffer needs at least one field")
    out: dict[str, tuple[int, ...]] = {}
    for name, shape in fields.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"field name {name!r} must be a Python identifier")
        shp = (shape,) if isinstance(shape, int | np.integer) else tuple(shape)
        if not all(isinstance(d, int | np.integer) and d >= 1 for d in shp):
            raise ValueError(f"field {name!r}: shape must be positive ints, got {shape!r}")
        out[name] = tuple(int(d) for d in shp)
    return out


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions with uniform sampling (with replacement).

    Args:
        capacity: maximum number of transitions; the oldest are overwritten when full.
        fields: name -> per-transition shape, e.g. ``{"obs": (19,), "reward": ()}``.
        seed: seeds the buffer's own ``np.random.Generator`` used by ``sample``.
        dtype: dtype of every field (float32 by default, what torch wants).
    """

    def __init__(
        self,
        capacity: int,
        fields: FieldSpec,
        seed: int = 0,
        dtype: npt.DTypeLike = np.float32,
    ) -> None:
        if int(capacity) < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.fields = _normalize_fields(fields)
        self.dtype = np.dtype(dtype)
        self._check_finite = np.issubdtype(self.dtype, np.inexact)
        self._data = {
            name: np.empty((self.capacity, *shape), dtype=self.dtype)
            for name, shape in self.fields.items()
        }
        self.rng = np.random.default_rng(seed)
        self.size = 0  # valid transitions
        self.ptr = 0  # next write position (the oldest transition once full)
        self.n_added = 0  # transitions ever added

    @staticmethod
    def nbytes_for(capacity: int, fields: FieldSpec, dtype: npt.DTypeLike = np.float32) -> int:
        """Bytes a full buffer of this layout commits (pages are committed as it fills)."""
        per_item = sum(math.prod(s) for s in _normalize_fields(fields).values())
        return int(capacity) * per_item * np.dtype(dtype).itemsize

    @property
    def nbytes(self) -> int:
        """Bytes this buffer commits when full."""
        return self.nbytes_for(self.capacity, self.fields, self.dtype)

    def __len__(self) -> int:
        return self.size

    @property
    def full(self) -> bool:
        return self.size == self.capacity

    # --------------------------------------------------------------- writing
    def _validated(self, values: Mapping[str, Any], batched: bool) -> tuple[dict, int]:
        """Cast and check all fields before any write; returns (arrays, n)."""
        given, expected = set(values), set(self.fields)
        if given != expected:
            raise ValueError(
                f"ReplayBuffer fields mismatch: missing {sorted(expected - given)}, "
                f"unexpected {sorted(given - expected)}; expected {sorted(expected)}"
            )
        arrays: dict[str, np.ndarray] = {}
        n = -1
        for name, shape in self.fields.items():
            v = values[name]
            if isinstance(v, torch.Tensor):
                v = v.detach().cpu().numpy()
            arr = np.asarray(v, dtype=self.dtype)
            if batched:
                if arr.ndim != len(shape) + 1 or arr.shape[1:] != shape:
                    want = str(("n", *shape)).replace("'", "")
                    raise ValueError(f"field {name!r}: expected shape {want}, got {arr.shape}")
                if n == -1:
                    n = arr.shape[0]
                elif arr.shape[0] != n:
                    raise ValueError(
                        f"field {name!r}: batch length {arr.shape[0]} != {n} of the others"
                    )
            elif arr.shape != shape:
                raise ValueError(f"field {name!r}: expected shape {shape}, got {arr.shape}")
            if self._check_finite and not np.isfinite(arr).all():
                raise ValueError(f"field {name!r} contains NaN or inf; transition refused")
            arrays[name] = arr
        return arrays, (n if batched else 1)

    def add(self, **fields: Any) -> None:
        """Add one transition (each field with its own shape; scalars for shape ())."""
        arrays, _ = self._validated(fields, batched=False)
        for name, arr in arrays.items():
            self._data[name][self.ptr] = arr
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.n_added += 1

    def add_batch(self, **fields: Any) -> None:
        """Add n transitions at once (each field (n, *shape)), e.g. a whole episode.

        Wraps around the ring; with n > capacity only the last ``capacity`` survive, as if
        added one by one.
        """
        arrays, n = self._validated(fields, batched=True)
        if n == 0:
            return
        self.n_added += n
        if n > self.capacity:
            skip = n - self.capacity
            arrays = {k: v[skip:] for k, v in arrays.items()}
            self.ptr = (self.ptr + skip) % self.capacity
            n = self.capacity
        first = min(n, self.capacity - self.ptr)
        for name, arr in arrays.items():
            dst = self._data[name]
            dst[self.ptr : self.ptr + first] = arr[:first]
            if first < n:
                dst[: n - first] = arr[first:]
        self.ptr = (self.ptr + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    # -------------------------------------------------------------- reading
    def sample_indices(self, batch_size: int) -> np.ndarray:
        """Uniform indices (with replacement) into the valid part, from the buffer's rng."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        return self.rng.integers(0, self.size, size=batch_size)

    def get(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """Copies of the transitions at storage indices idx (each field (len(idx), *shape))."""
        return {name: arr[idx] for name, arr in self._data.items()}

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """A uniform batch with replacement: field -> (batch_size, *shape) array (copies)."""
        return self.get(self.sample_indices(batch_size))

    # ------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """Contents up to size (torch tensors that *share* memory with the buffer, so
        save before adding more) and plain values: loads with torch.load(weights_only=True).
        """
        return {
            "capacity": self.capacity,
            "fields": {k: list(v) for k, v in self.fields.items()},
            "dtype": self.dtype.str,
            "size": self.size,
            "ptr": self.ptr,
            "n_added": self.n_added,
            "rng": self.rng.bit_generator.state,
            "data": {k: torch.from_numpy(v[: self.size]) for k, v in self._data.items()},
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from ``state_dict()``: same capacity, fields and dtype required."""
        fields = _normalize_fields({k: tuple(v) for k, v in state["fields"].items()})
        if int(state["capacity"]) != self.capacity or fields != self.fields:
            raise ValueError(
                f"buffer layout mismatch: state capacity {state['capacity']} fields {fields}, "
                f"buffer capacity {self.capacity} fields {self.fields}"
            )
        if np.dtype(state["dtype"]) != self.dtype:
            raise ValueError(f"buffer dtype mismatch: state {state['dtype']} vs {self.dtype}")
        size, ptr = int(state["size"]), int(state["ptr"])
        if not (0 <= size <= self.capacity and 0 <= ptr < self.capacity):
            raise ValueError(f"invalid buffer state: size {size}, ptr {ptr}")
        for name in self.fields:
            src = state["data"][name]
            src = src.numpy() if isinstance(src, torch.Tensor) else np.asarray(src)
            if src.shape != (size, *self.fields[name]):
                raise ValueError(f"field {name!r}: stored shape {src.shape}, expected size {size}")
            self._data[name][:size] = src
        self.size, self.ptr, self.n_added = size, ptr, int(state["n_added"])
        self.rng.bit_generator.state = state["rng"]

    def transitions(self, start: int, end: int) -> dict[str, np.ndarray]:
        """Copies of the transitions numbered ``start``..``end - 1`` in the order they were
        added (0 = the first ever), so a segment on disk can hold exactly what is new.

        Transition ``k`` always sits at ``k % capacity``; only those still held (the last
        ``size``) can be read. ValueError otherwise.
        """
        oldest = self.n_added - self.size
        if not oldest <= start <= end <= self.n_added:
            raise ValueError(f"transitions {start}..{end} are not all held (held: "
                             f"{oldest}..{self.n_added})")
        idx = np.arange(start, end) % self.capacity
        return {name: arr[idx] for name, arr in self._data.items()}

    def restore_transitions(self, segments: list[tuple[int, Mapping[str, Any]]],
                            n_added: int) -> None:
        """Refill the buffer from ``(first number, field arrays)`` segments that together
        hold every transition a buffer with ``n_added`` additions holds, so it is in the
        state it was in (same slots, same ``ptr``); the sampling rng is left as it is.

        Raises:
            ValueError: a segment of another layout, or one that leaves a gap.
        """
        held = min(int(n_added), self.capacity)
        oldest = int(n_added) - held
        checked: list[tuple[int, dict[str, np.ndarray]]] = []
        pos = oldest
        for start, data in sorted(segments, key=lambda s: s[0]):
            arrays = {}
            for name, shape in self.fields.items():
                if name not in data:
                    raise ValueError(f"segment at {start} lacks field {name!r}")
                src = data[name]
                arr = src.numpy() if isinstance(src, torch.Tensor) else np.asarray(src)
                if arr.dtype != self.dtype or arr.shape[1:] != shape:
                    raise ValueError(f"segment at {start}: field {name!r} is {arr.dtype} "
                                     f"{arr.shape[1:]}, the buffer {self.dtype} {shape}")
                arrays[name] = arr
            length = {len(a) for a in arrays.values()}
            if len(length) != 1:
                raise ValueError(f"segment at {start}: fields of different lengths")
            end = start + length.pop()
            if end <= pos:
                continue  # wholly overwritten since (or a duplicate)
            if start > pos:
                raise ValueError(f"transitions {pos}..{start} are missing")
            skip = pos - start
            checked.append((pos, {k: v[skip:] for k, v in arrays.items()}))
            pos = end
        if pos < n_added:
            raise ValueError(f"transitions {pos}..{n_added} are missing")
        if pos > n_added:
            raise ValueError(f"segments run to {pos}, past the {n_added} transitions added")
        for start, arrays in checked:
            idx = np.arange(start, start + len(next(iter(arrays.values())))) % self.capacity
            for name, arr in arrays.items():
                self._data[name][idx] = arr
        self.size, self.ptr, self.n_added = held, int(n_added) % self.capacity, int(n_added)


SEGMENT_FORMAT = "pccl-replay-segment-v1"
_SEGMENT_NAME = re.compile(r"^(\d{12})-(\d{12})\.pt$")


class ReplayFolder:
    """The replay buffer on disk as append-only segment files, so that every checkpoint
    can carry its replay at the cost of the few transitions added since the last one.

    A segment ``<first>-<end>.pt`` holds the transitions numbered first..end-1 (in the
    order they were added), written as tmp file -> fsync -> rename, and loads with
    ``torch.load(weights_only=True)``. The folder's size is bounded: segments whose
    transitions the ring has overwritten are deleted at each save, so it holds what the
    buffer holds plus at most one partly overwritten segment.

    Which segments belong to a checkpoint is the checkpoint's business: it records how many
    transitions had been added (``n_added``) when it was written, and a segment that starts
    at or after that (written just before a kill, never checkpointed) is dropped.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def segments(self) -> list[tuple[int, int, Path]]:
        """(first, end, path) of every complete segment file, oldest first."""
        if not self.folder.is_dir():
            return []
        found = []
        for path in self.folder.iterdir():
            match = _SEGMENT_NAME.match(path.name)
            if match:
                found.append((int(match.group(1)), int(match.group(2)), path))
        return sorted(found)

    def nbytes(self) -> int:
        """Bytes the folder's segment files take on disk."""
        return sum(path.stat().st_size for _, _, path in self.segments())

    def save(self, buffer: ReplayBuffer, since: int) -> None:
        """Write the transitions added since number ``since`` (those still held) as one
        segment, then delete the segments the ring has overwritten since."""
        start = max(int(since), buffer.n_added - buffer.size)
        if start < buffer.n_added:
            data = {k: torch.from_numpy(v)
                    for k, v in buffer.transitions(start, buffer.n_added).items()}
            path = self.folder / f"{start:012d}-{buffer.n_added:012d}.pt"
            atomic_torch_save(path, {"format": SEGMENT_FORMAT, "start": start,
                                "end": buffer.n_added, "data": data})
        self.prune(buffer.n_added - buffer.size, buffer.n_added)

    def prune(self, oldest: int, n_added: int) -> None:
        """Delete segments that hold nothing of transitions ``oldest``..``n_added - 1``
        (overwritten, or written after the checkpoint that counts ``n_added``) and any
        half-written file."""
        for first, end, path in self.segments():
            if end <= oldest or first >= n_added or end > n_added:
                path.unlink(missing_ok=True)
        if self.folder.is_dir():
            for tmp in self.folder.glob("*.tmp"):
                tmp.unlink(missing_ok=True)

    def load(self, buffer: ReplayBuffer, n_added: int) -> int:
        """Refill ``buffer`` (its layout) with the segments of a checkpoint that counted
        ``n_added`` transitions; return how many it now holds. The folder is not changed.

        Raises:
            ValueError: a segment missing, unreadable or of another layout.
        """
        segments = []
        for first, end, path in self.segments():
            if end > n_added:
                continue  # written after that checkpoint: not part of it
            try:
                state = torch.load(path, map_location="cpu", weights_only=True)
            except Exception as exc:  # torch raises many types for truncated files
                raise ValueError(f"{path} cannot be loaded ({type(exc).__name__})") from exc
            if not isinstance(state, dict) or state.get("format") != SEGMENT_FORMAT or \
                    state.get("start") != first or state.get("end") != end:
                raise ValueError(f"{path} is not a {SEGMENT_FORMAT} file of its name's range")
            segments.append((first, state["data"]))
        buffer.restore_transitions(segments, n_added)
        return len(buffer)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every transition the segments hold, oldest first, field by field: what a run
        stored, for a look at it without building a buffer (empty dict if none)."""
        parts: dict[str, list[np.ndarray]] = {}
        pos = None
        for first, end, path in self.segments():
            state = torch.load(path, map_location="cpu", weights_only=True)
            skip = 0 if pos is None else max(0, pos - first)
            for name, tensor in state["data"].items():
                parts.setdefault(name, []).append(tensor.numpy()[skip:])
            pos = end
        return {name: np.concatenate(chunks) for name, chunks in parts.items()}

    def clear(self) -> None:
        """Delete every segment (a buffer that starts again from empty)."""
        self.prune(0, 0)


def atomic_torch_save(path: Path, payload: dict[str, Any]) -> None:
    """torch.save ``payload`` as tmp -> fsync -> rename, so a kill leaves no half file (the
    replay segments and, through ``training.checkpoint``, the checkpoints)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as fh:
        torch.save(payload, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
