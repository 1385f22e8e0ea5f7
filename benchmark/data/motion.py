"""Moving or resting: the one definition, derived from the measured velocity noise.

A sample counts as **moving** when, on at least one joint ``j``, the measured (feedback) velocity exceeds ``k``
times that joint's velocity-noise standard deviation::

    moving[t] = any_j |qd[t, j]| > k sigma_j,    k = K_SIGMA = 4

and as **resting** otherwise. ``sigma_j`` [rad/s] is given by the dataset when it knows it (``noise_std``), or
estimated from the recording itself (:func:`velocity_noise_std`):

* The estimate works on the **second difference** of the velocity, ``d[t] = qd[t+1] - 2 qd[t] + qd[t-1]``. For
  white measurement noise of std ``sigma`` it has std ``sqrt(6) sigma``; the motion contributes only
  ``jerk dt^2`` (zero at rest and in constant-velocity cruise, small in smooth moves), so rest *and* most of the
  motion carry the noise alone. (The first difference keeps ``qdd dt``, which for slow, long moves is of the order
  of the noise and inflated the estimate up to 15x on short twin clips.)
* The rest of the motion (the jerky onsets of brisk moves) is removed by **iterative clipping**: start from the
  larger of the median-based scale ``1.4826 median|d| / sqrt(6)`` and the smallest non-zero ``|d| / sqrt(6)`` (the
  quantisation step, where quantisation makes the median zero), keep ``|d| <= c sqrt(6) sigma`` with
  ``c = CLIP_SIGMA = 2.5``, take the RMS of what is kept divided by ``sqrt(6)`` and by the truncation factor
  ``sqrt(1 - 2 c phi(c) / (2 Phi(c) - 1)) = 0.955`` (the RMS of a Gaussian clipped at ``+-c`` sigma), and repeat
  until the kept set no longer changes. Medians alone do not work here: the twin's velocity is quantised in steps
  of ``3.8e-3`` rad/s, coarser than its ``2e-3`` rad/s noise, so most differences at rest are exactly zero; the
  clipped RMS sees the quantisation as noise, which it is (``sigma`` comes out ~``2.3e-3``, i.e.
  ``sqrt(noise^2 + step^2 / 12)``).
* ``sigma`` is estimated per joint over the samples given (per clip in :mod:`benchmark.data.windows`).

Why ``k = 4``: for Gaussian noise a resting joint exceeds ``4 sigma`` with probability ``6.3e-5`` per sample, so
with six joints ``< 0.04 %`` of resting samples are called moving (``k = 3``: 1.6 %). What ``k`` costs is the
start and end of each move, where the true speed of every joint is still below ``4 sigma`` (~0.01 rad/s on the
twin): those samples are called resting. No hold or hysteresis is applied: at ``k = 4`` isolated noise crossings
are already negligible, and a hold would call the resting neighbours of every move moving (twin rests last
5-70 samples). The labels are for scoring only (never a model input), so they need not be causal.

Measured on the twin (truth = the noise-free velocity ``extra['qd_true']`` of clips generated with
``keep_components=True``; resting when ``max_j |qd_true| < 1e-6`` rad/s, moving otherwise), full-size default
config, 182 clips, 458,146 resting and 683,353 moving samples: noise scale 1: 100.0 % of resting and 97.9 % of
moving samples classified right; noise scale 3: 99.99 % / 96.7 %; noise scale 6: 99.98 % / 95.4 %. The former fixed
``1e-3`` rad/s threshold, below the noise, called 91.5 % of the resting samples moving. ``tests/test_motion.py``
holds a small twin to >= 95 % on both at noise scales 1 and 3.
"""

from __future__ import annotations

import math

import numpy as np

#: moving when some |qd_j| > K_SIGMA sigma_j (module docstring)
K_SIGMA = 4.0
#: clipping level of the noise estimate, in units of the current estimate (module docstring)
CLIP_SIGMA = 2.5
#: std of the second difference of white noise, in units of the noise std: sqrt(1 + 4 + 1)
_D2_GAIN = math.sqrt(6.0)
_MAX_ITER = 100


def _truncation_factor(c: float) -> float:
    """RMS of a unit Gaussian clipped to ``[-c, c]``: ``sqrt(1 - 2 c phi(c) / (2 Phi(c) - 1))``."""
    phi = math.exp(-0.5 * c * c) / math.sqrt(2.0 * math.pi)
    mass = math.erf(c / math.sqrt(2.0))
    return math.sqrt(1.0 - 2.0 * c * phi / mass)


def velocity_noise_std(qd: np.ndarray, clip: float = CLIP_SIGMA) -> np.ndarray:
    """Robust per-joint std [rad/s] of the measurement noise of a velocity recording ``qd`` (T, n) [rad/s].

    Clipped RMS of the second difference (module docstring). A joint whose second difference is identically zero
    (noise-free or constant velocity) gets 0; fewer than 3 samples raise ``ValueError``.
    """
    qd = np.asarray(qd, dtype=float)
    if qd.ndim != 2:
        raise ValueError(f"qd must have shape (T, n), got {qd.shape}")
    if qd.shape[0] < 3:
        raise ValueError(f"need at least 3 velocity samples to estimate the noise, got {qd.shape[0]}")
    if not clip > 0:
        raise ValueError(f"clip must be > 0, got {clip}")
    d = np.abs(np.diff(qd, n=2, axis=0))
    corr = _D2_GAIN * _truncation_factor(clip)
    out = np.zeros(qd.shape[1])
    for j in range(qd.shape[1]):
        a = d[:, j]
        nonzero = a[a > 0]
        if nonzero.size == 0:
            continue
        s = max(1.4826 * float(np.median(a)), float(nonzero.min())) / _D2_GAIN
        keep = None
        for _ in range(_MAX_ITER):
            new = a <= clip * _D2_GAIN * s
            if keep is not None and np.array_equal(new, keep):
                break
            keep = new
            s = float(np.sqrt(np.mean(np.square(a[keep])))) / corr
        out[j] = s
    return out


def moving_thresholds(qd: np.ndarray, noise_std: np.ndarray | float | None = None, k: float = K_SIGMA
                      ) -> np.ndarray:
    """Per-joint speed [rad/s] above which a sample is moving: ``k sigma_j``.

    ``noise_std``: velocity-noise std [rad/s] per joint (or one for all) when the dataset gives it; ``None``
    estimates it from ``qd`` (T, n) [rad/s] with :func:`velocity_noise_std`.
    """
    qd = np.asarray(qd, dtype=float)
    if qd.ndim != 2:
        raise ValueError(f"qd must have shape (T, n), got {qd.shape}")
    if not k > 0:
        raise ValueError(f"k must be > 0, got {k}")
    if noise_std is None:
        sigma = velocity_noise_std(qd)
    else:
        sigma = np.broadcast_to(np.asarray(noise_std, dtype=float), (qd.shape[1],)).copy()
        if np.any(~(sigma >= 0)):
            raise ValueError(f"noise_std must be >= 0 rad/s per joint, got {sigma}")
    return k * sigma


def moving_mask(qd: np.ndarray, noise_std: np.ndarray | float | None = None, k: float = K_SIGMA) -> np.ndarray:
    """``(T,)`` bool: the arm moves at sample ``t`` (some ``|qd[t, j]| > k sigma_j``); resting is its negation.

    ``qd`` (T, n) measured joint velocity [rad/s]; ``noise_std`` as :func:`moving_thresholds`.
    """
    qd = np.asarray(qd, dtype=float)
    return np.any(np.abs(qd) > moving_thresholds(qd, noise_std, k), axis=1)
