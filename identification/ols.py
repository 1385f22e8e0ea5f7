"""Ordinary and weighted least squares on the base parameters (methods ``ols`` and ``wls`` of
:func:`identification.identify.identify`), and the per-joint row weights every method uses."""

from __future__ import annotations

import numpy as np

from identification.base import BaseParameters
from identification.least_squares import LeastSquaresData


def _solve_base(acc: LeastSquaresData, base: BaseParameters, weights: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares on the base columns: ``(x, (W_b^T Omega W_b)^-1)``."""
    return acc.solve(weights, base.base_idx)


def _ols(acc: LeastSquaresData, base: BaseParameters, n: int, **_: object) -> dict:
    w = np.ones(n)
    x, cov_u = _solve_base(acc, base, w)
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows * n - base.rank, 1)
    sigma2 = rss.sum() / dof
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u) * sigma2), theta=None, weights=w, rss=rss)


def _noise_std(acc: LeastSquaresData, base: BaseParameters, n: int) -> np.ndarray:
    x, _ = _solve_base(acc, base, np.ones(n))
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows - base.rank / n, 1.0)
    return np.sqrt(np.maximum(rss / dof, 1e-300))


def _weights(acc: LeastSquaresData, base: BaseParameters, n: int, weights, default: str) -> np.ndarray:
    """Per-joint row weights ``1 / sigma_j`` from ``weights`` (noise std per joint [Nm]) or estimated/unit."""
    if weights is None:
        if default == "unit":
            return np.ones(n)
        return 1.0 / _noise_std(acc, base, n)
    sigma = np.broadcast_to(np.asarray(weights, dtype=float), (n,))
    if np.any(~(sigma > 0)):
        raise ValueError(f"weights are per-joint noise standard deviations [Nm] and must be > 0, got {sigma}")
    return 1.0 / sigma


def _wls(acc: LeastSquaresData, base: BaseParameters, n: int, weights=None, **_: object) -> dict:
    w = _weights(acc, base, n, weights, default="estimate")
    x, cov_u = _solve_base(acc, base, w)
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u)), theta=None, weights=w,
                rss=acc.rss(x, cols=base.base_idx))

