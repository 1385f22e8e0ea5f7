"""Ridge regression with the weight chosen on validation data: the one least-squares solver of the learners
(ARX, and the ARX-initialised linear skip path of the networks)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

DEFAULT_ALPHAS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0)


def solve_ridge(gram: np.ndarray, zty: np.ndarray, n: int, zv: np.ndarray, yv: np.ndarray,
                alphas: Sequence[float] = DEFAULT_ALPHAS) -> tuple[np.ndarray, float, list[float]]:
    """Ridge coefficients ``(D, k)`` from ``gram = Z^T Z`` (D x D), ``zty = Z^T y`` (D x k) over ``n`` rows; the
    weight ``alpha`` (relative to the mean eigenvalue of ``Z^T Z / n``) with the lowest MSE on ``(zv, yv)`` wins.

    Returns ``(coef, alpha, validation MSE per alpha)``. One eigendecomposition serves every alpha."""
    evals, evecs = np.linalg.eigh(gram / n)
    evals = np.maximum(evals, 0.0)
    scale = float(np.mean(evals)) or 1.0
    proj = evecs.T @ (zty / n)
    scores, coefs = [], []
    for a in alphas:
        c = evecs @ (proj / (evals + a * scale)[:, None])
        coefs.append(c)
        scores.append(float(np.mean((zv @ c - yv) ** 2)))
    k = int(np.argmin(scores))
    return coefs[k], float(alphas[k]), scores
