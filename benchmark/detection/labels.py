"""Labelling real contact episodes (pushes on a held arm) in recordings that come unlabelled from their source.

A dataset with such recordings (:meth:`benchmark.datasets.base.Dataset.contact_recordings`; the UR10e's pushes:
:mod:`benchmark.datasets.ur10e_contacts`) gives the residual ``r = tau - model(q, qd, qdd)`` [Nm] of each recording
under its own identified model; the labels here are made from it by a documented, reproducible, **offline**
(non-causal) change detector (:func:`label_episodes`). Nothing here loads a file or identifies a model.

Noise scale
    ``sigma_j = 1.4826 MAD(diff r_j) / sqrt 2`` per joint and file (the difference removes the level shifts that
    stiction leaves after a push).
Detector (a median baseline with hysteresis)
    The baseline ``b`` is the median of the residual over the last ``baseline_s`` of quiet samples (the first
    ``baseline_s`` of the file to start). An episode **starts** where some ``|r_j - b_j| > k_on sigma_j``; its onset is
    moved back to the first sample of the excursion (the last sample before it where every ``|r_j - b_j| < k_back
    sigma_j``, plus one). It **ends** at the first sample from which the residual stays within a band of width
    ``2 k_settle sigma_j`` on every joint for ``settle_s`` (a push leaves the residual at a new level -- the joints'
    stiction holds it -- so "back to the old baseline" would never end it); the baseline restarts from that settled
    stretch. Episodes closer than ``merge_s`` are merged; episodes shorter than ``min_s`` or whose largest
    ``|r_j - b_j|`` stays below ``k_peak sigma_j`` are dropped (weak touches are not labelled as pushes).
Uncertainty
    The detector is rerun over a grid of its parameters (:data:`VARIANTS`: ``k_on`` 4-12, ``k_back`` 1-3,
    ``settle_s`` 0.4-0.6 s). For each labelled episode the onsets (and ends) of the matching episodes of every variant
    (the variant's episode whose onset is nearest, within ``[onset - 0.5 s, end]``) give the onset jitter (max - min,
    [s]) and the support (share of variants that find it). The episode list is that of the default parameters.

:func:`label_episodes` returns the episodes with their uncertainty and the residual traces (:class:`PushLabels`).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import asdict, dataclass, field, replace

import numpy as np

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class LabelParams:
    """Parameters of the push labeller (module docstring); thresholds in units of ``sigma_j``, times in s."""

    k_on: float = 6.0
    k_back: float = 2.0
    k_settle: float = 4.0
    settle_s: float = 0.5
    baseline_s: float = 1.0
    merge_s: float = 0.5
    min_s: float = 0.25
    k_peak: float = 15.0


#: the parameter grid of the onset-uncertainty estimate
VARIANTS: tuple[LabelParams, ...] = tuple(
    replace(LabelParams(), k_on=k_on, k_back=k_back, settle_s=settle_s)
    for k_on, k_back, settle_s in itertools.product((4.0, 6.0, 8.0, 12.0), (1.0, 2.0, 3.0), (0.4, 0.5, 0.6)))


@dataclass(frozen=True)
class PushEpisode:
    """One labelled push: file, onset and end [s] (clip time, 0 = first kept row), the joint of the largest
    deviation (0-based) and that deviation [Nm], onset/end jitter over the parameter grid [s], support (0-1)."""

    file: str
    onset_s: float
    end_s: float
    joint: int
    peak_nm: float
    onset_jitter_s: float = 0.0
    end_jitter_s: float = 0.0
    support: float = 1.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class PushLabels:
    """The episodes, the residual of each file (``{file: {"t", "r", "sigma"}}``), the parameters and the model."""

    episodes: list[PushEpisode]
    traces: dict[str, dict] = field(default_factory=dict)
    params: LabelParams = field(default_factory=LabelParams)
    model: str = ""
    gains: str = ""

    def to_dict(self, max_points: int = 1200) -> dict:
        """JSON-able; traces thinned to at most ``max_points`` samples per file (for the figure)."""
        tr = {}
        for f, d in self.traces.items():
            step = max(1, int(np.ceil(len(d["t"]) / max_points)))
            tr[f] = {"t": np.asarray(d["t"])[::step].tolist(), "r": np.asarray(d["r"])[::step].tolist(),
                     "sigma": np.asarray(d["sigma"]).tolist()}
        return {"episodes": [e.to_dict() for e in self.episodes], "traces": tr, "params": asdict(self.params),
                "model": self.model, "gains": self.gains, "n_variants": len(VARIANTS),
                "method": "median baseline + hysteresis on the identified model's residual (offline, non-causal); "
                          "see benchmark.detection.labels"}


def noise_scale(r: np.ndarray) -> np.ndarray:
    """``1.4826 MAD(diff r) / sqrt 2`` per joint [Nm] (robust to level shifts and to the pushes themselves)."""
    d = np.diff(np.asarray(r, float), axis=0)
    s = 1.4826 * np.median(np.abs(d - np.median(d, axis=0)), axis=0) / np.sqrt(2.0)
    return np.maximum(s, 1e-6)


def detect_episodes(t: np.ndarray, r: np.ndarray, params: LabelParams = LabelParams(),
                    sigma: np.ndarray | None = None) -> list[tuple[float, float, int, float]]:
    """Episodes ``(onset [s], end [s], joint, peak deviation [Nm])`` in one residual ``r`` (T, n) [Nm] at times
    ``t`` [s] (module docstring)."""
    t = np.asarray(t, float)
    r = np.asarray(r, float)
    sig = noise_scale(r) if sigma is None else np.asarray(sigma, float)
    T = len(t)
    p = params

    def idx_after(k: int, dur: float) -> int:
        return int(np.searchsorted(t, t[k] + dur))

    raw: list[tuple[int, int, np.ndarray]] = []  # (onset row, end row, baseline)
    b = np.median(r[:max(idx_after(0, p.baseline_s), 2)], axis=0)
    quiet0, k = 0, 0
    while k < T:
        if np.max(np.abs(r[k] - b) / sig) > p.k_on:
            j = k
            while j > quiet0 and np.max(np.abs(r[j - 1] - b) / sig) >= p.k_back:
                j -= 1
            onset = j
            e = k
            while e < T:
                e2 = idx_after(e, p.settle_s)
                if e2 >= T:
                    e = T
                    break
                w = r[e:e2]
                if np.max((w.max(axis=0) - w.min(axis=0)) / sig) < 2.0 * p.k_settle:
                    break
                e += 1
            raw.append((onset, min(e, T - 1), b.copy()))
            if e >= T:
                break
            e2 = idx_after(e, p.settle_s)
            b = np.median(r[e:e2], axis=0)
            quiet0, k = e, e2
            continue
        lo = max(quiet0, int(np.searchsorted(t, t[k] - p.baseline_s)))
        if k - lo >= 10:
            b = np.median(r[lo:k + 1], axis=0)
        k += 1
    merged: list[list] = []
    for on, en, base in raw:
        if merged and t[on] - t[merged[-1][1]] < p.merge_s:
            merged[-1][1] = en
        else:
            merged.append([on, en, base])
    out = []
    for on, en, base in merged:
        dev = np.abs(r[on:max(en, on + 1)] - base)
        z = dev.max(axis=0) / sig
        j = int(np.argmax(z))
        if t[en] - t[on] >= p.min_s and z[j] >= p.k_peak:
            out.append((float(t[on]), float(t[en]), j, float(dev[:, j].max())))
    return out


def _match(ep: tuple, others: list[tuple]) -> tuple | None:
    on, en = ep[0], ep[1]
    cand = [o for o in others if on - 0.5 <= o[0] <= en]
    return min(cand, key=lambda o: abs(o[0] - on)) if cand else None


def label_episodes(residuals: dict[str, dict], params: LabelParams = LabelParams(),
                   variants: tuple[LabelParams, ...] = VARIANTS, model: str = "", gains: str = "") -> PushLabels:
    """Episodes of every recording with their uncertainty, and the residual traces (module docstring).

    ``residuals``: ``{file: {"t" [s], "r" (T, n) [Nm], "sigma" (n,) [Nm]}}``, the residual of each recording under
    the dataset's identified model (``sigma``: :func:`noise_scale` of ``r``); ``model`` and ``gains`` describe
    them on the labels."""
    episodes: list[PushEpisode] = []
    for name, d in residuals.items():
        ref = detect_episodes(d["t"], d["r"], params, d["sigma"])
        alt = [detect_episodes(d["t"], d["r"], v, d["sigma"]) for v in variants]
        for ep in ref:
            hits = [m for a in alt if (m := _match(ep, a)) is not None]
            ons = [h[0] for h in hits] + [ep[0]]
            ens = [h[1] for h in hits] + [ep[1]]
            episodes.append(PushEpisode(file=name, onset_s=ep[0], end_s=ep[1], joint=ep[2], peak_nm=ep[3],
                                        onset_jitter_s=float(max(ons) - min(ons)),
                                        end_jitter_s=float(max(ens) - min(ens)),
                                        support=len(hits) / max(len(variants), 1)))
    return PushLabels(episodes=episodes, traces=residuals, params=params, model=model, gains=gains)
