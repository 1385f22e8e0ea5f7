"""Metrics of a torque prediction, per joint, on one set of samples.

Definitions (the paper's Eq. 5 and Tables III-V):

* ``mae_j = mean |tau_hat - tau|`` [Nm] per joint; ``sum_mae`` is the sum over joints (the paper's "cumulative error").
* ``rmse_j = sqrt(mean (tau_hat - tau)^2)`` [Nm].
* ``pct_max_j = 100 * mae_j / max_op_j``: the error as a percentage of the joint's **maximum operating torque**, defined
  as the observed maximum ``|tau|`` of that joint over the evaluated (test) samples of the set. This is what the
  paper's per-table values imply (MAE / Error% differs per table and joint 3 exceeds joint 2).
  ``mean_pct_max`` averages it over joints.
* ``pct_rms_j = 100 * mae_j / rms(tau_j)``: the error relative to the joint's RMS torque, a scale that a single peak
  cannot move.
* moving / resting: the same metrics on samples where the arm moves and where it rests, as the windows' ``moving``
  flag says; the one definition (some ``|qd_j| > 4 sigma_j``, ``sigma_j`` the measured velocity-noise std) is
  :mod:`benchmark.data.motion`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Metrics:
    """Per-joint metrics (lists, joint 1 first) and their summaries, JSON-serialisable."""

    n_samples: int
    mae: list[float]
    rmse: list[float]
    max_op: list[float]
    rms_tau: list[float]
    pct_max: list[float]
    pct_rms: list[float]
    sum_mae: float
    sum_rmse: float
    mean_pct_max: float

    def to_dict(self) -> dict:
        return asdict(self)


def _safe_pct(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    return np.where(den > 0, 100.0 * num / np.where(den > 0, den, 1.0), np.nan)


def compute(pred: np.ndarray, target: np.ndarray, max_op: np.ndarray | None = None) -> Metrics:
    """Metrics of ``pred`` against ``target`` (both (N, n) in Nm). ``max_op`` defaults to ``max |target|``."""
    pred = np.asarray(pred, dtype=float)
    target = np.asarray(target, dtype=float)
    if pred.shape != target.shape or pred.ndim != 2:
        raise ValueError(f"prediction {pred.shape} and target {target.shape} must both be (N, n)")
    if pred.shape[0] == 0:
        raise ValueError("no samples to evaluate")
    if not np.all(np.isfinite(pred)):
        raise ValueError("prediction holds NaN or inf")
    err = pred - target
    mae = np.mean(np.abs(err), axis=0)
    rmse = np.sqrt(np.mean(err**2, axis=0))
    mx = np.max(np.abs(target), axis=0) if max_op is None else np.asarray(max_op, dtype=float)
    rms_tau = np.sqrt(np.mean(target**2, axis=0))
    pct_max = _safe_pct(mae, mx)
    return Metrics(
        n_samples=int(pred.shape[0]),
        mae=mae.tolist(),
        rmse=rmse.tolist(),
        max_op=mx.tolist(),
        rms_tau=rms_tau.tolist(),
        pct_max=pct_max.tolist(),
        pct_rms=_safe_pct(mae, rms_tau).tolist(),
        sum_mae=float(mae.sum()),
        sum_rmse=float(rmse.sum()),
        mean_pct_max=float(np.nanmean(pct_max)),
    )


def compute_all(pred: np.ndarray, target: np.ndarray, moving: np.ndarray | None = None) -> dict[str, dict]:
    """``{"all": ..., "moving": ..., "resting": ...}`` metric dicts; the maxima are those of all samples."""
    mx = np.max(np.abs(np.asarray(target, dtype=float)), axis=0)
    out = {"all": compute(pred, target, mx).to_dict()}
    if moving is not None:
        moving = np.asarray(moving, dtype=bool)
        for name, mask in (("moving", moving), ("resting", ~moving)):
            if mask.sum() > 0:
                out[name] = compute(pred[mask], target[mask], mx).to_dict()
    return out
