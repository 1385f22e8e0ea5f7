"""Standardisation of windows and targets (NumPy only, so the linear predictors never import torch)."""

from __future__ import annotations

import numpy as np


class Standardizer:
    """Per-column mean/std over all leading axes; ``std == 0`` columns are left unscaled (std 1)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.asarray(std, dtype=np.float64)

    @classmethod
    def fit(cls, a: np.ndarray) -> Standardizer:
        flat = np.asarray(a, dtype=np.float64).reshape(-1, a.shape[-1])
        std = flat.std(axis=0)
        return cls(flat.mean(axis=0), np.where(std > 1e-12, std, 1.0))

    @classmethod
    def fit_windows(cls, x: np.ndarray, idx: np.ndarray | None = None, chunk: int = 16384) -> Standardizer:
        """Per-feature statistics over all rows of the windows ``x[idx]`` (B, W, F), in chunks (no full copy)."""
        n = x.shape[0] if idx is None else idx.size
        s1 = np.zeros(x.shape[-1])
        s2 = np.zeros(x.shape[-1])
        shift = None  # sums of (x - shift) avoid the cancellation of E[x^2] - E[x]^2 when |mean| >> std
        for s in range(0, n, chunk):
            c = np.asarray(x[s:s + chunk] if idx is None else x[idx[s:s + chunk]], dtype=np.float64)
            c = c.reshape(-1, x.shape[-1])
            if shift is None:
                shift = c.mean(axis=0)
            c = c - shift
            s1 += c.sum(axis=0)
            s2 += np.square(c).sum(axis=0)
        m = n * x.shape[1]
        d = s1 / m
        std = np.sqrt(np.maximum(s2 / m - d ** 2, 0.0))
        return cls(shift + d, np.where(std > 1e-12, std, 1.0))

    def transform(self, a: np.ndarray) -> np.ndarray:
        return (np.asarray(a, dtype=np.float64) - self.mean) / self.std

    def inverse(self, a: np.ndarray) -> np.ndarray:
        return np.asarray(a, dtype=np.float64) * self.std + self.mean
