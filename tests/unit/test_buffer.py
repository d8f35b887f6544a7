"""ReplayBuffer: ring semantics, validation, sampling, determinism and persistence."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest
import torch

from pccl_agent.replay.buffer import ReplayBuffer

FIELDS = {"obs": (3,), "action": (2,), "reward": (), "next_obs": (3,), "done": ()}


def transition(i: float) -> dict[str, np.ndarray]:
    """One transition whose every field encodes i, so rows can be traced after sampling."""
    return {
        "obs": np.full(3, i),
        "action": np.full(2, i),
        "reward": np.float32(i),
        "next_obs": np.full(3, i + 0.5),
        "done": np.float32(i % 2),
    }


def episode(start: int, n: int) -> dict[str, np.ndarray]:
    idx = np.arange(start, start + n, dtype=np.float64)
    return {
        "obs": np.repeat(idx[:, None], 3, axis=1),
        "action": np.repeat(idx[:, None], 2, axis=1),
        "reward": idx.copy(),
        "next_obs": np.repeat(idx[:, None] + 0.5, 3, axis=1),
        "done": idx % 2,
    }


def test_add_len_and_ring_overwrite() -> None:
    buf = ReplayBuffer(4, FIELDS, seed=0)
    assert len(buf) == 0 and not buf.full
    for i in range(6):
        buf.add(**transition(i))
    assert len(buf) == 4 and buf.full and buf.n_added == 6
    assert buf.ptr == 2
    # Positions 0, 1 overwritten by transitions 4, 5; 2, 3 still hold 2, 3.
    np.testing.assert_array_equal(buf._data["reward"], [4, 5, 2, 3])
    np.testing.assert_array_equal(buf._data["obs"][:, 0], [4, 5, 2, 3])
    assert buf._data["obs"].dtype == np.float32


@pytest.mark.parametrize("capacity", [1, 5, 7, 16])
def test_add_batch_matches_one_by_one(capacity: int) -> None:
    """Vectorized episodes (with wraparound and n > capacity) == the same adds one by one."""
    batched = ReplayBuffer(capacity, FIELDS, seed=0)
    single = ReplayBuffer(capacity, FIELDS, seed=0)
    start = 0
    for n in [3, 0, 4, 1, 9, 2, 20, 5]:
        ep = episode(start, n)
        batched.add_batch(**ep)
        for k in range(n):
            single.add(**{name: v[k] for name, v in ep.items()})
        start += n
        assert (len(batched), batched.ptr, batched.n_added) == (
            len(single),
            single.ptr,
            single.n_added,
        )
        for name in FIELDS:
            np.testing.assert_array_equal(
                batched._data[name][: len(batched)], single._data[name][: len(single)]
            )


def test_sample_shapes_dtype_and_rows_consistent() -> None:
    buf = ReplayBuffer(100, FIELDS, seed=1)
    buf.add_batch(**episode(0, 10))
    batch = buf.sample(64)
    assert set(batch) == set(FIELDS)
    for name, shape in FIELDS.items():
        assert batch[name].shape == (64, *shape)
        assert batch[name].dtype == np.float32
    # Every field of a sampled row comes from the same transition, and only valid rows.
    i = batch["reward"]
    assert np.all((i >= 0) & (i < 10))
    np.testing.assert_array_equal(batch["obs"], np.repeat(i[:, None], 3, axis=1))
    np.testing.assert_array_equal(batch["next_obs"][:, 0], i + 0.5)
    np.testing.assert_array_equal(batch["done"], i % 2)
    # Samples are copies: writing to them leaves the buffer alone.
    batch["obs"][:] = -1
    assert buf._data["obs"][:10].min() >= 0


def test_sample_is_uniform_over_valid_part() -> None:
    buf = ReplayBuffer(1000, {"x": ()}, seed=3)
    buf.add_batch(x=np.arange(10))
    counts = np.bincount(buf.sample(20_000)["x"].astype(int), minlength=10)
    assert counts.shape == (10,)
    assert counts.min() > 1700 and counts.max() < 2300  # 2000 each expected


def test_sampling_determinism() -> None:
    def draws(seed: int) -> list[np.ndarray]:
        buf = ReplayBuffer(50, FIELDS, seed=seed)
        buf.add_batch(**episode(0, 30))
        return [buf.sample(16)["reward"] for _ in range(5)]

    for a, b in zip(draws(7), draws(7), strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, b) for a, b in zip(draws(7), draws(8), strict=True))


def test_sample_empty_raises() -> None:
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(10, FIELDS, seed=0).sample(4)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ["obs", "reward", "done"])
def test_nonfinite_refused_and_buffer_untouched(field: str, bad: float) -> None:
    buf = ReplayBuffer(10, FIELDS, seed=0)
    buf.add(**transition(1))
    t = transition(2)
    t[field] = np.array(t[field], dtype=np.float64)
    t[field][...] = bad
    with pytest.raises(ValueError, match=f"{field}.*NaN"):
        buf.add(**t)
    ep = episode(5, 4)
    ep[field][2] = bad
    with pytest.raises(ValueError, match=f"{field}.*NaN"):
        buf.add_batch(**ep)
    assert len(buf) == 1 and buf.ptr == 1 and buf.n_added == 1


def test_wrong_fields_and_shapes_raise() -> None:
    buf = ReplayBuffer(10, FIELDS, seed=0)
    t = transition(0)
    with pytest.raises(ValueError, match=r"missing \['done'\]"):
        buf.add(**{k: v for k, v in t.items() if k != "done"})
    with pytest.raises(ValueError, match=r"unexpected \['goal'\]"):
        buf.add(**t, goal=np.zeros(3))
    with pytest.raises(ValueError, match=r"'obs': expected shape \(3,\), got \(4,\)"):
        buf.add(**{**t, "obs": np.zeros(4)})
    ep = episode(0, 4)
    with pytest.raises(ValueError, match=r"'reward': expected shape \(n,\), got \(4, 1\)"):
        buf.add_batch(**{**ep, "reward": ep["reward"][:, None]})
    with pytest.raises(ValueError, match="batch length 3 != 4"):
        buf.add_batch(**{**ep, "action": ep["action"][:3]})
    assert len(buf) == 0
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(0, FIELDS, seed=0)
    with pytest.raises(ValueError, match="shape"):
        ReplayBuffer(10, {"obs": (0,)}, seed=0)
    with pytest.raises(ValueError, match="identifier"):
        ReplayBuffer(10, {"bad name": (1,)}, seed=0)


def test_state_dict_round_trip_weights_only() -> None:
    buf = ReplayBuffer(8, FIELDS, seed=5)
    buf.add_batch(**episode(0, 11))  # wrapped
    buf.sample(3)  # advance the rng
    blob = io.BytesIO()
    torch.save(buf.state_dict(), blob)
    blob.seek(0)
    state = torch.load(blob, weights_only=True)

    restored = ReplayBuffer(8, FIELDS, seed=999)
    restored.load_state_dict(state)
    assert (len(restored), restored.ptr, restored.n_added) == (len(buf), buf.ptr, buf.n_added)
    for name in FIELDS:
        np.testing.assert_array_equal(restored._data[name], buf._data[name])
    for _ in range(3):  # same rng stream and same contents -> same batches
        a, b = buf.sample(5), restored.sample(5)
        for name in FIELDS:
            np.testing.assert_array_equal(a[name], b[name])
    buf.add_batch(**episode(100, 3))
    restored.add_batch(**episode(100, 3))
    np.testing.assert_array_equal(buf._data["obs"], restored._data["obs"])

    with pytest.raises(ValueError, match="layout mismatch"):
        ReplayBuffer(9, FIELDS, seed=0).load_state_dict(state)


def test_partial_state_dict_holds_only_size() -> None:
    buf = ReplayBuffer(1000, FIELDS, seed=0)
    buf.add_batch(**episode(0, 7))
    state = buf.state_dict()
    assert state["data"]["obs"].shape == (7, 3)


def test_nbytes_for_paper_layout() -> None:
    paper = {"obs": (19,), "action": (6,), "reward": (), "next_obs": (19,), "done": ()}
    assert ReplayBuffer.nbytes_for(5_000_000, paper) == 5_000_000 * 46 * 4  # 920 MB
    assert ReplayBuffer.nbytes_for(10, {"x": (2, 3)}, dtype=np.float64) == 10 * 6 * 8
    assert ReplayBuffer(10, paper, seed=0).nbytes == 10 * 46 * 4


def test_big_buffer_commits_pages_lazily() -> None:
    """A 5e6-transition buffer (920 MB when full) costs almost nothing until written."""

    def rss_bytes() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    paper = {"obs": (19,), "action": (6,), "reward": (), "next_obs": (19,), "done": ()}
    before = rss_bytes()
    buf = ReplayBuffer(5_000_000, paper, seed=0)
    buf.add_batch(**{k: np.zeros((100, *s)) for k, s in buf.fields.items()})
    assert rss_bytes() - before < 50 * 2**20
    del buf
