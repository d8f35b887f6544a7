"""RunningNormalizer: running mean/std, the std floor, clipping, both libraries, state."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pccl_agent.algos.normalizer import RunningNormalizer


def test_statistics_match_numpy_over_all_batches_seen() -> None:
    rng = np.random.default_rng(0)
    norm = RunningNormalizer(3)
    batches = [rng.normal(2.0, 3.0, size=(n, 3)) for n in (5, 40, 1)]
    for b in batches:
        norm.update(b)
    every = np.concatenate(batches)
    np.testing.assert_allclose(norm.mean, every.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(norm.std, every.std(axis=0), rtol=1e-9)


def test_a_constant_input_uses_the_std_floor_and_results_are_clipped() -> None:
    norm = RunningNormalizer(2, clip=5.0, eps=0.01)
    norm.update(np.ones((10, 2)))
    np.testing.assert_allclose(norm.std, 0.01)
    np.testing.assert_allclose(norm.normalize(np.array([1.02, 2.0])), [2.0, 5.0], rtol=1e-5)


def test_numpy_and_torch_inputs_normalize_alike_in_float32() -> None:
    norm = RunningNormalizer(4)
    norm.update(np.random.default_rng(1).normal(size=(50, 4)))
    x = np.random.default_rng(2).normal(size=(7, 4)).astype(np.float32)
    by_numpy = norm.normalize(x)
    by_torch = norm.normalize(torch.from_numpy(x))
    assert by_numpy.dtype == np.float32 and by_torch.dtype == torch.float32
    np.testing.assert_allclose(by_torch.numpy(), by_numpy, rtol=1e-6)


def test_state_round_trips_and_a_wrong_dim_is_refused() -> None:
    norm = RunningNormalizer(3)
    norm.update(np.arange(12.0).reshape(4, 3))
    again = RunningNormalizer(3)
    again.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(again.mean, norm.mean)
    np.testing.assert_array_equal(again.std, norm.std)
    with pytest.raises(ValueError, match="dim mismatch"):
        RunningNormalizer(2).load_state_dict(norm.state_dict())


@pytest.mark.parametrize("bad", [np.array([[np.nan, 0.0, 0.0]]), np.array([[np.inf, 0, 0]])])
def test_a_non_finite_batch_is_refused_and_changes_nothing(bad: np.ndarray) -> None:
    norm = RunningNormalizer(3)
    norm.update(np.ones((2, 3)))
    with pytest.raises(ValueError, match="NaN or inf"):
        norm.update(bad)
    assert norm.count == 2.0
