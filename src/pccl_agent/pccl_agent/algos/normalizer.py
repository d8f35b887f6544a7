"""Running mean/std input normalizer (as in the OpenAI HER baselines), ROS-free.

Statistics are accumulated in float64 (sum, sum of squares, count) so millions of updates
do not drift; ``normalize`` returns ``clip((x - mean) / std, -clip, clip)`` with
``std = sqrt(max(var, eps**2))``, for numpy arrays and torch tensors alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def _to_numpy(x: np.ndarray | torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


class RunningNormalizer:
    """Per-dimension running mean/std of observations, with clipping of the result.

    Args:
        dim: size of the last axis of the inputs.
        clip: normalized values are clipped to [-clip, clip].
        eps: floor on the standard deviation (a constant input maps to (x - mean) / eps).
    """

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-2) -> None:
        if dim <= 0:
            raise ValueError(f"dim must be positive, got {dim}")
        if not clip > 0:
            raise ValueError(f"clip must be > 0, got {clip}")
        if not eps > 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self.dim = int(dim)
        self.clip = float(clip)
        self.eps = float(eps)
        self.count = 0.0
        self.sum = np.zeros(self.dim, dtype=np.float64)
        self.sumsq = np.zeros(self.dim, dtype=np.float64)
        self._refresh()

    def _refresh(self) -> None:
        """Recompute mean/std from the accumulators and the float32/torch caches."""
        if self.count > 0:
            self.mean = self.sum / self.count
            var = np.maximum(self.sumsq / self.count - self.mean**2, 0.0)
            self.std = np.sqrt(np.maximum(var, self.eps**2))
        else:
            self.mean = np.zeros(self.dim, dtype=np.float64)
            self.std = np.ones(self.dim, dtype=np.float64)
        self._mean32 = self.mean.astype(np.float32)
        self._inv_std32 = (1.0 / self.std).astype(np.float32)
        self._mean_t = torch.from_numpy(self._mean32)
        self._inv_std_t = torch.from_numpy(self._inv_std32)

    def update(self, batch: np.ndarray | torch.Tensor) -> None:
        """Add a batch of observations, shape (n, dim) or (dim,), to the statistics."""
        x = _to_numpy(batch).astype(np.float64).reshape(-1, self.dim)
        if not np.isfinite(x).all():
            raise ValueError("RunningNormalizer.update: batch contains NaN or inf")
        self.count += float(x.shape[0])
        self.sum += x.sum(axis=0)
        self.sumsq += np.square(x).sum(axis=0)
        self._refresh()

    def normalize(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Normalize x (..., dim); float32 out, same library (numpy or torch) as in."""
        if isinstance(x, torch.Tensor):
            y = (x - self._mean_t) * self._inv_std_t
            return torch.clamp(y, -self.clip, self.clip)
        y = (np.asarray(x, dtype=np.float32) - self._mean32) * self._inv_std32
        return np.clip(y, -self.clip, self.clip)

    def state_dict(self) -> dict[str, Any]:
        """Accumulators as plain numpy arrays and floats (copies)."""
        return {
            "dim": self.dim,
            "clip": self.clip,
            "eps": self.eps,
            "count": self.count,
            "sum": self.sum.copy(),
            "sumsq": self.sumsq.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict()`` output; arrays may be numpy or torch tensors."""
        if int(state["dim"]) != self.dim:
            raise ValueError(f"normalizer dim mismatch: state {state['dim']} vs {self.dim}")
        self.clip = float(state["clip"])
        self.eps = float(state["eps"])
        self.count = float(state["count"])
        self.sum = _to_numpy(state["sum"]).astype(np.float64).reshape(self.dim)
        self.sumsq = _to_numpy(state["sumsq"]).astype(np.float64).reshape(self.dim)
        self._refresh()
