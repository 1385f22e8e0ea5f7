"""Preprocessing as the paper (Section III): torque from current, acceleration from the 2 Hz low-passed velocity.

* torque ``tau = K1 K2 I`` (paper Eq. 2: K1 = 0.19 Nm/A joints 1-3, 0.11 joints 4-6, K2 = 100) or the robot's own
  drive gains (UR10e ``drvGains``): :func:`torque_from_current` with ``robot.drive_gain``;
* acceleration ``qdd`` = central difference of the feedback velocity low-passed at ``cutoff_hz`` = 2 Hz;
* position, velocity and torque unfiltered.

Two filter variants (every result records which one it used, see :attr:`Prepared.filter`):

* ``"zero_phase"`` (the paper's): 2nd-order Butterworth run forward and backward (``filtfilt``; effective 4th
  order, -6 dB at the cut-off) + central difference ``(v[k+1] - v[k-1]) / (t[k+1] - t[k-1])``. Uses future
  samples: not admissible as a forecast input.
* ``"causal"`` (default for the forecast task): 2nd-order Butterworth run forward only (``lfilter`` with the
  initial state at rest on the first sample; -3 dB at the cut-off) + the backward difference
  ``(v[k] - v[k-1]) / (t[k] - t[k-1])``, the causal counterpart of the central difference (the central difference
  at k would need v[k+1]). ``qdd[k]`` depends on samples ``<= k`` only.

Irregular sampling (UR10e: 8-12 ms steps): the velocity is first resampled onto a uniform grid at the median rate
(linear interpolation), filtered there, and interpolated back to the sample times; differences use the real time
stamps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from benchmark.data.schema import Clip

FILTERS = ("causal", "zero_phase")
DEFAULT_CUTOFF_HZ = 2.0
FILTER_ORDER = 2
DEFAULT_FILTER = {"forecast": "causal", "forecast_planned": "causal", "inverse_dynamics": "zero_phase"}
UNIFORM_RTOL = 1e-3  # time steps within this relative spread count as uniform


def torque_from_current(current: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Joint torque [Nm] = drive gain [Nm/A] x motor current [A] (per joint)."""
    return np.asarray(current, float) * np.asarray(gain, float)


def lowpass(x: np.ndarray, fs: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ, kind: str = "causal",
            order: int = FILTER_ORDER) -> np.ndarray:
    """Butterworth low-pass of ``x`` (T, ...) sampled at ``fs`` [Hz] along axis 0, ``kind`` causal or zero_phase."""
    if kind not in FILTERS:
        raise ValueError(f"unknown filter kind {kind!r}; expected one of {FILTERS}")
    if not 0 < cutoff_hz < fs / 2:
        raise ValueError(f"cut-off {cutoff_hz} Hz must lie in (0, fs/2 = {fs / 2:.4g} Hz)")
    b, a = scipy.signal.butter(order, cutoff_hz, fs=fs)
    x = np.asarray(x, float)
    if kind == "zero_phase":
        padlen = min(3 * max(len(a), len(b)), x.shape[0] - 1)
        return scipy.signal.filtfilt(b, a, x, axis=0, padlen=padlen)
    zi = scipy.signal.lfilter_zi(b, a)
    zi = zi.reshape((-1,) + (1,) * (x.ndim - 1)) * x[:1]
    y, _ = scipy.signal.lfilter(b, a, x, axis=0, zi=zi)
    return y


def _is_uniform(t: np.ndarray) -> bool:
    dt = np.diff(t)
    return bool(dt.size == 0 or (dt.max() - dt.min()) <= UNIFORM_RTOL * np.median(dt))


def filtered_velocity(t: np.ndarray, qd: np.ndarray, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                      kind: str = "causal") -> np.ndarray:
    """``qd`` low-passed at ``cutoff_hz``; irregular time stamps go through a uniform grid (see module doc)."""
    t = np.asarray(t, float)
    if _is_uniform(t):
        return lowpass(qd, 1.0 / np.median(np.diff(t)), cutoff_hz, kind)
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    if kind == "causal":
        # causal resampling: the grid value at g uses samples <= g only (zero-order hold of the last sample)
        idx = np.searchsorted(t, grid, side="right") - 1
        vg = qd[np.clip(idx, 0, len(t) - 1)]
        yg = lowpass(vg, 1.0 / dt, cutoff_hz, kind)
        back = np.searchsorted(grid, t, side="right") - 1
        return yg[np.clip(back, 0, len(grid) - 1)]
    vg = np.column_stack([np.interp(grid, t, qd[:, j]) for j in range(qd.shape[1])])
    yg = lowpass(vg, 1.0 / dt, cutoff_hz, kind)
    return np.column_stack([np.interp(t, grid, yg[:, j]) for j in range(qd.shape[1])])


def acceleration(t: np.ndarray, qd: np.ndarray, kind: str = "causal", cutoff_hz: float = DEFAULT_CUTOFF_HZ
                 ) -> np.ndarray:
    """Joint acceleration [rad/s^2] from feedback velocity: 2 Hz low-pass + difference (module doc)."""
    t = np.asarray(t, float)
    v = filtered_velocity(t, np.asarray(qd, float), cutoff_hz, kind)
    a = np.zeros_like(v)
    if len(t) < 3:
        return a
    if kind == "zero_phase":
        a[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
        a[0] = (v[1] - v[0]) / (t[1] - t[0])
        a[-1] = (v[-1] - v[-2]) / (t[-1] - t[-2])
    else:
        a[1:] = (v[1:] - v[:-1]) / (t[1:] - t[:-1])[:, None]
    return a


@dataclass
class Prepared:
    """A clip ready for windows: float arrays (T, n); ``filter`` records the acceleration variant used."""

    t: np.ndarray  # s
    q: np.ndarray  # rad
    qd: np.ndarray  # rad/s
    qdd: np.ndarray  # rad/s^2 (filtered velocity, differenced)
    tau: np.ndarray  # Nm
    filter: str
    cutoff_hz: float
    name: str = ""
    tau_true: np.ndarray | None = None  # Nm, noise-free torque (twin only)

    def __len__(self) -> int:
        return int(self.t.shape[0])


def prepare(clip: Clip, filter: str = "causal", gain: np.ndarray | None = None,
            cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> Prepared:
    """Preprocess one clip. Torque: ``clip.tau`` if present, else ``gain x clip.current`` (``gain`` required)."""
    if clip.tau is not None:
        tau = np.asarray(clip.tau, float)
    elif clip.current is not None and gain is not None:
        tau = torque_from_current(clip.current, gain)
    else:
        raise ValueError(f"clip {clip.meta.name}: no torque, and no drive gain to convert its current")
    qdd = acceleration(clip.t, clip.qd, kind=filter, cutoff_hz=cutoff_hz)
    return Prepared(t=np.asarray(clip.t, float), q=np.asarray(clip.q, float), qd=np.asarray(clip.qd, float),
                    qdd=qdd, tau=tau, filter=filter, cutoff_hz=cutoff_hz, name=clip.meta.name,
                    tau_true=clip.extra.get("tau_true"))


# --- resampling ----------------------------------------------------------------------------------------------------
#: anti-alias filter of :func:`resample`: elliptic (Cauer) low-pass of this order, ...
RESAMPLE_ORDER = 8
#: ... pass-band ripple [dB] (0.1 % in amplitude), minimum stop-band attenuation [dB] (0.1 %), ...
RESAMPLE_RIPPLE_DB = 0.01
RESAMPLE_STOP_DB = 60.0
#: ... and the pass-band edge at this fraction of the new Nyquist frequency (0.4 x the new rate)
RESAMPLE_CUTOFF = 0.8


def resample(t: np.ndarray, x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Signals ``x`` (T, ...) at times ``t`` [s] resampled to ``rate_hz`` [Hz], below their own rate.

    Anti-alias filter first: a causal elliptic low-pass (``scipy.signal.ellip``, order :data:`RESAMPLE_ORDER`,
    second-order sections started at rest on the first sample) whose pass band ends at :data:`RESAMPLE_CUTOFF` x the
    new Nyquist frequency: the band keeps its amplitude (ripple :data:`RESAMPLE_RIPPLE_DB` dB) and every tone that
    would alias into it (above ``rate_hz`` - cut-off) is attenuated by at least :data:`RESAMPLE_STOP_DB` dB.
    Causal, like the hardware filter of a sensor sampled at the lower rate: no sample takes anything from later
    samples (the forecast task stays honest). Every signal of a clip gets the same filter, so the same delay (at
    24 Hz: 67-70 ms from 0.5 to 2 Hz, about 0.65 / cut-off). Then the filtered signal is interpolated linearly at
    ``t[0] + k / rate_hz``. Irregular time stamps first go through a uniform grid at the median step (linear
    interpolation).

    Returns ``(t_new [s], x_new)``. ``ValueError`` when ``rate_hz`` is not below the signals' rate.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if t.shape[0] < 2:
        raise ValueError(f"resampling needs at least 2 samples, got {t.shape[0]}")
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    if not (np.isfinite(rate_hz) and 0 < rate_hz < fs * (1 - 1e-9)):
        raise ValueError(f"resample rate {rate_hz:g} Hz must be > 0 and below the signal's rate {fs:.6g} Hz")
    flat = x.reshape(x.shape[0], -1)
    if _is_uniform(t):
        grid, xg = t, flat
    else:
        grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
        xg = np.column_stack([np.interp(grid, t, flat[:, j]) for j in range(flat.shape[1])])
    sos = scipy.signal.ellip(RESAMPLE_ORDER, RESAMPLE_RIPPLE_DB, RESAMPLE_STOP_DB, RESAMPLE_CUTOFF * rate_hz / 2,
                             fs=fs, output="sos")
    zi = scipy.signal.sosfilt_zi(sos)[:, :, None] * xg[0][None, None, :]
    y, _ = scipy.signal.sosfilt(sos, xg, axis=0, zi=zi)
    t_new = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    out = np.column_stack([np.interp(t_new, grid, y[:, j]) for j in range(y.shape[1])])
    return t_new, out.reshape((t_new.shape[0],) + x.shape[1:])


def resample_clip(clip: Clip, rate_hz: float) -> Clip:
    """``clip`` resampled to ``rate_hz`` [Hz] (:func:`resample`): ``q``, ``qd``, ``tau``, ``current`` and every
    per-sample extra (``qdd``, ``tau_true``, ...) through the same filter; ``meta.extra["resampled_from_hz"]``
    records the clip's own rate (the median step's)."""
    from dataclasses import replace

    T = len(clip)
    names = ["q", "qd"] + [k for k in ("tau", "current") if getattr(clip, k) is not None]
    extras = [k for k, v in clip.extra.items() if np.ndim(v) >= 1 and np.shape(v)[0] == T]
    cols = [np.asarray(getattr(clip, k), float).reshape(T, -1) for k in names]
    cols += [np.asarray(clip.extra[k], float).reshape(T, -1) for k in extras]
    widths = [c.shape[1] for c in cols]
    t_new, y = resample(clip.t, np.hstack(cols), rate_hz)
    parts = np.split(y, np.cumsum(widths)[:-1], axis=1)
    shaped = {}
    for k, part in zip(names + extras, parts):
        ref = getattr(clip, k) if k in names else clip.extra[k]
        shaped[k] = part.reshape((t_new.shape[0],) + np.shape(ref)[1:])
    meta = replace(clip.meta, extra={**clip.meta.extra,
                                     "resampled_from_hz": float(1.0 / np.median(np.diff(clip.t)))})
    return replace(clip, t=t_new, meta=meta, **{k: shaped[k] for k in names},
                   extra={**clip.extra, **{k: shaped[k] for k in extras}})
