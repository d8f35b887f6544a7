"""The replay buffer on disk as append-only segments (``ReplayFolder``): a resume refills the
buffer slot for slot, whatever was written after the checkpoint is dropped, a gap is
refused, and the folder stays as small as the buffer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pccl_agent.replay.buffer import ReplayBuffer, ReplayFolder

FIELDS = {"obs": (3,), "reward": ()}


def filled(capacity: int, n: int, seed: int = 0) -> ReplayBuffer:
    """A buffer that had ``n`` transitions added, transition k holding k in every slot."""
    buffer = ReplayBuffer(capacity, FIELDS, seed=seed)
    for start in range(0, n, 7):  # episodes of 7 (the last shorter)
        k = np.arange(start, min(start + 7, n), dtype=np.float32)
        buffer.add_batch(obs=np.repeat(k[:, None], 3, axis=1), reward=k)
    return buffer


def saved_every(folder: ReplayFolder, capacity: int, n: int, every: int
                ) -> tuple[ReplayBuffer, list[int]]:
    """Fill a buffer with ``n`` transitions, saving a segment every ``every`` added (what
    the trainer does at each checkpoint); return it and the ``n_added`` of each save."""
    buffer = ReplayBuffer(capacity, FIELDS)
    saves, since = [], 0
    for k in range(n):
        buffer.add(obs=np.full(3, k, dtype=np.float32), reward=float(k))
        if buffer.n_added % every == 0:
            folder.save(buffer, since)
            since = buffer.n_added
            saves.append(since)
    return buffer, saves


def same_state(a: ReplayBuffer, b: ReplayBuffer) -> bool:
    return (a.size, a.ptr, a.n_added) == (b.size, b.ptr, b.n_added) and all(
        np.array_equal(a._data[k][: a.size], b._data[k][: b.size]) for k in a.fields)


@pytest.mark.parametrize(("capacity", "n", "every"), [(100, 40, 10), (25, 93, 10),
                                                      (25, 93, 40)])
def test_segments_give_back_the_buffer_slot_for_slot(tmp_path: Path, capacity: int,
                                                     n: int, every: int) -> None:
    folder = ReplayFolder(tmp_path / "replay")
    original, saves = saved_every(folder, capacity, n, every)
    checkpointed = saves[-1]
    reference = ReplayBuffer(capacity, FIELDS)
    for k in range(checkpointed):
        reference.add(obs=np.full(3, k, dtype=np.float32), reward=float(k))
    again = ReplayBuffer(capacity, FIELDS)
    assert folder.load(again, checkpointed) == min(checkpointed, capacity)
    assert same_state(again, reference)
    if checkpointed == original.n_added:
        assert same_state(again, original)
    # sampling draws the same transitions (the rng itself comes from the checkpoint)
    again.rng = np.random.default_rng(1)
    reference.rng = np.random.default_rng(1)
    assert np.array_equal(again.sample(16)["obs"], reference.sample(16)["obs"])


def test_the_folder_holds_no_more_than_the_buffer_plus_a_segment(tmp_path: Path) -> None:
    folder = ReplayFolder(tmp_path / "replay")
    buffer, _ = saved_every(folder, capacity=25, n=200, every=10)
    segments = folder.segments()
    held = sum(end - first for first, end, _ in segments)
    assert buffer.size <= held <= buffer.size + 10
    assert segments[0][1] > buffer.n_added - buffer.size  # none wholly overwritten
    per_transition = ReplayBuffer.nbytes_for(1, FIELDS)
    assert folder.nbytes() < held * per_transition + len(segments) * 2000  # file overhead


def test_a_segment_written_after_the_checkpoint_is_not_part_of_it(tmp_path: Path) -> None:
    """A kill between writing a segment and the checkpoint that counts it: the resume
    refills the buffer as the checkpoint left it, and the prune drops the orphan."""
    folder = ReplayFolder(tmp_path / "replay")
    _, saves = saved_every(folder, capacity=100, n=30, every=10)
    assert saves == [10, 20, 30]
    again = ReplayBuffer(100, FIELDS)
    assert folder.load(again, 20) == 20  # the checkpoint counted 20
    assert again.n_added == 20 and np.array_equal(again._data["reward"][:20], np.arange(20))
    folder.prune(0, 20)
    assert [(a, b) for a, b, _ in folder.segments()] == [(0, 10), (10, 20)]


def test_a_gap_is_refused_and_nothing_is_changed(tmp_path: Path) -> None:
    folder = ReplayFolder(tmp_path / "replay")
    saved_every(folder, capacity=100, n=30, every=10)
    folder.segments()[1][2].unlink()  # 10..20 lost
    target = filled(100, 5)
    before = target._data["reward"][:5].copy(), target.size, target.n_added
    with pytest.raises(ValueError, match=r"transitions 10\.\.20 are missing"):
        folder.load(target, 30)
    assert (target.size, target.n_added) == before[1:]
    assert np.array_equal(target._data["reward"][:5], before[0])


def test_a_truncated_or_foreign_segment_is_refused(tmp_path: Path) -> None:
    folder = ReplayFolder(tmp_path / "replay")
    saved_every(folder, capacity=100, n=20, every=10)
    path = folder.segments()[0][2]
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="cannot be loaded"):
        folder.load(ReplayBuffer(100, FIELDS), 20)
    other = ReplayFolder(tmp_path / "other")
    wide = ReplayBuffer(100, {"obs": (4,), "reward": ()})
    wide.add(obs=np.zeros(4), reward=0.0)
    other.save(wide, 0)
    with pytest.raises(ValueError, match="field 'obs'"):
        other.load(ReplayBuffer(100, FIELDS), 1)


def test_writes_are_atomic_and_leftovers_are_cleaned(tmp_path: Path) -> None:
    folder = ReplayFolder(tmp_path / "replay")
    buffer = filled(100, 12)
    folder.save(buffer, 0)
    assert not list(folder.folder.glob("*.tmp"))
    (folder.folder / "000000000012-000000000020.pt.tmp").write_bytes(b"half")  # a kill
    assert [(a, b) for a, b, _ in folder.segments()] == [(0, 12)]  # never read as a segment
    folder.save(filled(100, 12), 12)  # nothing new: no segment, leftovers go
    assert sorted(p.name for p in folder.folder.iterdir()) == ["000000000000-000000000012.pt"]
    assert np.array_equal(folder.arrays()["reward"], np.arange(12))
