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
"""

from __future__ import annotations

import math
from collections.abc import Mapping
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
