"""Labelling the UR10e push episodes (``collision/`` of the UR10e set: MEASURED, unlabelled in the source).

In ``collision/ur-20_01_22-push_pose_{1,2}.csv`` (about 18.5 s each at ~100 Hz) the arm holds a pose under position
control while a person pushes it by hand; the source gives no labels. The labels here are made by a documented,
reproducible, **offline** (non-causal) change detector on the residual of the identified model:

Residual
    ``r = tau - model(q, qd, qdd)`` [Nm] at the native rate, ``tau`` = drive gains (``drvGains`` by default) x current,
    ``model`` = LMI + viscous/Coulomb + rotor inertia identified on every unloaded excitation run of
    ``identification_data/`` (:func:`benchmark.ur10e_identification.identification_files`, zero-phase 2 Hz
    acceleration). The arm is almost still (|qd| < 0.03 rad/s), so the residual is the holding torque minus the
    model's gravity: flat at rest, shifted by the hand's torque during a push (tens of Nm on joints 1-3).
Noise scale
    ``sigma_j = 1.4826 MAD(diff r_j) / sqrt 2`` per joint and file (the difference removes the level shifts that
    stiction leaves after a push; the residual at rest is white: lag-1 autocorrelation 0.04). Measured: 0.5, 0.5,
    0.2, 0.12, 0.12, 0.12 Nm.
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

:func:`label_ur10e_pushes` returns the episodes; :func:`push_labels` also the residual traces for the figure.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

COLLISION_DIR = "collision"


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
    gains: str = "drvGains"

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


@lru_cache(maxsize=4)
def identified_model(root: str, gains: str = "drvGains"):
    """LMI + viscous/Coulomb + rotor inertia on the unloaded excitation runs of ``root`` (cached per process)."""
    from benchmark.data.ur10e import GAIN_SETS
    from benchmark.ur10e_identification import identification_files, load_samples
    from identification.identify import identify
    from identification.urdf import from_urdf

    g = GAIN_SETS[gains]
    robot = from_urdf(Path(root) / "ur10e.urdf", drive_gain=g, name="ur10e")
    s = load_samples(identification_files(Path(root)), g, "zero_phase")
    return identify(robot, s.q, s.qd, s.qdd, s.tau, method="lmi", friction="viscous_coulomb", rotor_inertia=True)


def collision_files(root: str | Path) -> list[Path]:
    """The push recordings (``collision/*.csv``), sorted."""
    return sorted((Path(root) / COLLISION_DIR).glob("*.csv"))


def push_residuals(root: str | Path, gains: str = "drvGains") -> dict[str, dict]:
    """``{file: {"t" [s], "r" (T, 6) [Nm], "sigma" (6,) [Nm]}}`` of every collision file at the native rate."""
    from benchmark.data.preprocess import acceleration
    from benchmark.data.ur10e import GAIN_SETS, load_ur10e_csv_report

    model = identified_model(str(Path(root).resolve()), gains)
    out = {}
    for f in collision_files(root):
        clip, _ = load_ur10e_csv_report(f, repair=True, gains=GAIN_SETS[gains])
        qdd = acceleration(clip.t, clip.qd, kind="zero_phase")
        r = clip.tau - model.predict(clip.q, clip.qd, qdd)
        out[f.name] = {"t": clip.t, "r": r, "sigma": noise_scale(r)}
    return out


def _match(ep: tuple, others: list[tuple]) -> tuple | None:
    on, en = ep[0], ep[1]
    cand = [o for o in others if on - 0.5 <= o[0] <= en]
    return min(cand, key=lambda o: abs(o[0] - on)) if cand else None


def push_labels(root: str | Path, gains: str = "drvGains", params: LabelParams = LabelParams(),
                variants: tuple[LabelParams, ...] = VARIANTS) -> PushLabels:
    """Episodes of every collision file with their uncertainty, and the residual traces (module docstring)."""
    res = push_residuals(root, gains)
    episodes: list[PushEpisode] = []
    for name, d in res.items():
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
    return PushLabels(episodes=episodes, traces=res, params=params,
                      model="LMI + viscous/Coulomb + rotor inertia on the unloaded UR10e excitation runs", gains=gains)


def label_ur10e_pushes(root: str | Path, gains: str = "drvGains") -> list[PushEpisode]:
    """The labelled push episodes of the UR10e ``collision/`` files in ``root`` (module docstring)."""
    return push_labels(root, gains).episodes
