"""Threshold detector on torque residuals: thresholds for a fixed false-alarm rate, detection metrics, ROC.

Residual ``r = tau_measured - predicted`` [Nm] (or a momentum observer's output), per joint, optionally a causal
moving average over ``smoothing`` samples (per clip). **Alarm** at sample ``k`` when some joint has
``|r_j(k) - m_j| > c_j``; ``m_j`` is the median of ``r_j`` on the contact-free data the thresholds are set on (a
constant model bias is calibrated away, nothing else).

**Events.** Alarm runs of one clip closer than ``merge`` samples are one event (a detector that fires keeps firing
while the residual hovers at its threshold). A *false alarm* is an event that starts on a contact-free sample; the rate
is events per hour of contact-free recording (moving and resting samples alike) [1/h].

**Thresholds for a rate** ``R`` [1/h] (:func:`set_thresholds`) on contact-free residuals of ``H`` hours:

1. per joint ``j``, the level ``c_j`` at which ``|r_j - m_j|`` has ``R / n`` events per hour:

   * *empirical* when the data hold at least ``min_events`` such events (``R H / n >= min_events``): the smallest
     level whose event count is ``<= floor(R H / n)`` (bisection on the sorted values);
   * *extrapolated* otherwise (a 1/h rate is not observable in minutes of data): peaks over threshold. Exceedance
     runs of ``|r_j - m_j|`` above a base level ``u`` (the 99, 98, 95, 90, 80 or 50 % quantile, the first with at
     least ``min_clusters`` runs; a run is a stretch of consecutive exceedances, so unmerged: the fitted rate is
     that of runs, at least that of merged events, which makes the threshold conservative) occur at ``lambda_u`` per
     hour; their peaks' excesses over ``u`` are taken
     exponential with their mean ``sigma`` (``tail="exponential"``, the default: the generalised Pareto tail with
     shape 0), so the rate of events above ``c > u`` is ``lambda_u exp(-(c - u) / sigma)`` and
     ``c = u + sigma ln(lambda_u / (R / n))``. ``tail="gpd"`` fits the shape ``xi`` too (``scipy.stats.genpareto``,
     location 0, ``xi`` clipped to [0, 0.5]) and solves ``lambda_u (1 + xi (c - u) / sigma)^(-1 / xi) = R / n``.
     The exponential tail is the default because the extrapolation spans three to four decades of rate: a shape
     fitted on a few dozen clusters (standard error ~0.2) moves the 1/h level by a factor of ten, and a bounded tail
     (``xi < 0``) fitted on minutes of data is no evidence of a bound;

2. when the data hold at least ``min_events`` events of the *combined* rate (``R H >= min_events``), one common factor
   ``s`` on all ``c_j`` is then bisected so that the alarm events of all joints together number ``<= floor(R H)`` with
   ``s`` as small as possible: on the data they were set on the thresholds give the configured rate (to one event).

With extrapolation the configured rate is a model's promise; the test set's measured false alarms per hour (on
contact-free samples never used for the thresholds) are what every table reports beside it.

**Per contact** (:func:`score`): detected when an alarm (any joint) occurs in ``[start, end + grace)``; delay = first
alarm sample - ``start`` [ms]; coverage = share of the contact's samples in alarm (a detector that only sees a push's
onset has a small coverage); ``joint_ok``: the contact's own joint is among the alarming ones at the detection sample.
The smallest detected torque per joint is the smallest ``|torque|`` of the joint's detected contacts; the smallest
*reliable* one is the smallest level from which on every contact of that joint (that level and all above) is detected.

**ROC** (:func:`roc`): the thresholds for the configured rate, times factors (a geometric sweep, 0.1 to 10 by
default): per factor the detection rate and the false alarms per hour *measured* on the contact-free test rows. Both
axes are measured on the test set, so the ROC does not depend on how well the validation data predicted the test
set's false-alarm rate; the validation only fixes the thresholds' per-joint proportions. ``alarm_time_pct`` is the
share of contact-free test samples in alarm: far below the noise the alarm hardly stops, merged events undercount,
and "detection" is the constant alarm; such points (alarm on > :data:`MAX_ALARM_TIME_PCT` % of the time) are left
out of every matched comparison and figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.detection.contacts import Contact

#: the tail models of the threshold extrapolation (``detection.tail``)
TAILS = ("exponential", "gpd")
#: base-level quantiles tried for the peaks-over-threshold fit, in this order
POT_QUANTILES = (0.99, 0.98, 0.95, 0.9, 0.8, 0.5)
XI_RANGE = (0.0, 0.5)
#: ROC points whose alarm is on for more of the contact-free test time than this [%] are not operating points
MAX_ALARM_TIME_PCT = 5.0


@dataclass(frozen=True)
class Rows:
    """Where the rows of a residual array come from: ``clip`` (B,) and ``sample`` (B,) index of each row; rows of one
    clip are contiguous and in time order. ``rate_hz`` [Hz]."""

    clip: np.ndarray
    sample: np.ndarray
    rate_hz: float

    def __len__(self) -> int:
        return int(self.clip.shape[0])

    @property
    def hours(self) -> float:
        return len(self) / self.rate_hz / 3600.0

    def segments(self) -> list[tuple[int, int]]:
        """``(begin, end)`` row ranges of the clips, in order."""
        if len(self) == 0:
            return []
        cut = np.flatnonzero(np.diff(self.clip) != 0) + 1
        edges = np.concatenate([[0], cut, [len(self)]])
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]

    def row_of(self) -> dict[int, tuple[int, int]]:
        """clip -> ``(first row, first sample)``."""
        return {int(self.clip[a]): (a, int(self.sample[a])) for a, _ in self.segments()}


@dataclass
class Thresholds:
    """Per-joint thresholds ``c`` [Nm] about the centres ``m`` [Nm], for ``rate_per_h`` false alarms per hour."""

    c: np.ndarray
    m: np.ndarray
    rate_per_h: float
    method: str  # "empirical" | "extrapolated" | mixed per joint "empirical/extrapolated"
    hours: float  # contact-free hours they were set on
    events_on_set: int  # alarm events on the data they were set on
    smoothing: int
    merge: int

    def to_dict(self) -> dict:
        return {"c_nm": self.c.tolist(), "center_nm": self.m.tolist(), "rate_per_h": self.rate_per_h,
                "method": self.method, "hours": self.hours, "events_on_set": self.events_on_set,
                "rate_on_set_per_h": self.events_on_set / self.hours if self.hours > 0 else float("nan"),
                "smoothing": self.smoothing, "merge": self.merge}


# --- residual conditioning and events ----------------------------------------------------------------------------
def smooth(r: np.ndarray, rows: Rows, m: int) -> np.ndarray:
    """Causal moving average over the last ``m`` samples of each clip (fewer at a clip's start); ``m = 1``: ``r``."""
    r = np.asarray(r, dtype=float)
    if m <= 1:
        return r
    out = np.empty_like(r)
    for a, b in rows.segments():
        cs = np.cumsum(np.vstack([np.zeros((1, r.shape[1])), r[a:b]]), axis=0)
        k = np.arange(1, b - a + 1)
        lo = np.maximum(k - m, 0)
        out[a:b] = (cs[k] - cs[lo]) / (k - lo)[:, None]
    return out


def event_starts(alarm: np.ndarray, rows: Rows, merge: int) -> np.ndarray:
    """Rows where an alarm event starts (runs closer than ``merge`` samples within a clip are one event)."""
    starts: list[int] = []
    alarm = np.asarray(alarm, dtype=bool)
    for a, b in rows.segments():
        on = np.flatnonzero(alarm[a:b])
        if on.size == 0:
            continue
        new = np.concatenate([[True], np.diff(on) > max(int(merge), 1)])
        starts.extend((a + on[new]).tolist())
    return np.asarray(starts, dtype=np.int64)


def count_events(alarm: np.ndarray, rows: Rows, merge: int, free: np.ndarray | None = None) -> int:
    """Alarm events (that start on a ``free`` row, when given)."""
    s = event_starts(alarm, rows, merge)
    return int(s.size if free is None else np.count_nonzero(np.asarray(free, bool)[s]))


def alarms(r: np.ndarray, th: Thresholds) -> np.ndarray:
    """``(B, n)`` per-joint alarms of an already smoothed residual."""
    return np.abs(np.asarray(r, float) - th.m) > th.c


# --- thresholds ----------------------------------------------------------------------------------------------
def _empirical_level(a: np.ndarray, rows: Rows, merge: int, target: int) -> float:
    """Smallest level of ``a`` (B,) with at most ``target`` events, on the falling branch of the event count.

    (Far below the noise the alarm never stops and a clip holds one long event: the count rises, then falls with the
    level. The search walks down the order statistics from the top, doubling the step, to the first level with more
    than ``target`` events, then bisects back up.)"""
    vals = np.sort(a)
    n = vals.size

    def events(i: int) -> int:
        return count_events(a > vals[i], rows, merge)

    hi = n - 1  # nothing exceeds the maximum: 0 events
    step = max(target, 1)
    lo = None
    while True:
        i = max(n - 1 - step, 0)
        if events(i) > target:
            lo = i
            break
        hi = i
        if i == 0:
            return float(vals[0])
        step *= 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if events(mid) <= target:
            hi = mid
        else:
            lo = mid
    return float(vals[hi])


def _clusters(a: np.ndarray, rows: Rows, merge: int, u: float) -> np.ndarray:
    """Peaks of the exceedance clusters of ``a`` above ``u``."""
    peaks = []
    above = a > u
    for a0, b0 in rows.segments():
        on = np.flatnonzero(above[a0:b0])
        if on.size == 0:
            continue
        brk = np.flatnonzero(np.diff(on) > max(int(merge), 1)) + 1
        for grp in np.split(on, brk):
            peaks.append(float(a[a0 + grp].max()))
    return np.asarray(peaks)


def _extrapolated_level(a: np.ndarray, rows: Rows, rate_per_h: float, min_clusters: int,
                        tail: str = "exponential") -> float:
    """Peaks-over-threshold level with ``rate_per_h`` events per hour (module docstring)."""
    import scipy.stats

    hours = rows.hours
    best: tuple[float, np.ndarray] | None = None
    for q in POT_QUANTILES:
        u = float(np.quantile(a, q))
        peaks = _clusters(a, rows, 1, u)
        if best is None or peaks.size > best[1].size:
            best = (u, peaks)
        if peaks.size >= min_clusters:
            break
    u, peaks = best
    lam_u = peaks.size / hours
    exc = peaks - u
    if peaks.size < 3 or not np.any(exc > 0):  # (near-)constant residual: nothing to fit
        return float(a.max()) if a.size else 0.0
    if lam_u <= rate_per_h:
        return u
    if tail == "gpd":
        xi, _, sigma = scipy.stats.genpareto.fit(exc, floc=0.0)
        if not (np.isfinite(xi) and np.isfinite(sigma) and sigma > 0):
            xi, sigma = 0.0, float(np.mean(exc))
        xi = float(np.clip(xi, *XI_RANGE))
    elif tail == "exponential":
        xi, sigma = 0.0, float(np.mean(exc))
    else:
        raise ValueError(f"tail must be one of {TAILS}, got {tail!r}")
    ratio = lam_u / rate_per_h
    if abs(xi) < 1e-6:
        return u + sigma * math.log(ratio)
    return u + sigma / xi * (ratio**xi - 1.0)


def set_thresholds(r: np.ndarray, rows: Rows, rate_per_h: float, *, smoothing: int = 1, merge: int = 1,
                   min_events: int = 5, min_clusters: int = 20, smoothed: bool = False,
                   tail: str = "exponential") -> Thresholds:
    """Thresholds for ``rate_per_h`` false alarms per hour on contact-free residuals ``r`` (B, n) [Nm] (module doc).

    ``smoothing`` [samples]: the causal moving average applied first (skipped when ``smoothed``); ``merge``
    [samples]: the event merge gap; ``min_events``: the smallest expected event count read off the data directly;
    ``min_clusters``: clusters wanted above the base level of the tail fit; ``tail``: ``"exponential"`` or
    ``"gpd"`` (module docstring).
    """
    if not rate_per_h > 0:
        raise ValueError(f"false-alarm rate must be > 0 per hour, got {rate_per_h}")
    x = np.asarray(r, float) if smoothed else smooth(r, rows, smoothing)
    n = x.shape[1]
    m = np.median(x, axis=0)
    a = np.abs(x - m)
    hours = rows.hours
    per_joint = rate_per_h / n
    c = np.empty(n)
    methods = []
    for j in range(n):
        if per_joint * hours >= min_events:
            c[j] = _empirical_level(a[:, j], rows, merge, int(math.floor(per_joint * hours)))
            methods.append("empirical")
        else:
            c[j] = _extrapolated_level(a[:, j], rows, per_joint, min_clusters, tail)
            methods.append("extrapolated")
    if rate_per_h * hours >= min_events:
        target = int(math.floor(rate_per_h * hours))

        def events(s: float) -> int:
            return count_events(np.any(a > c * s, axis=1), rows, merge)

        hi = 1.0
        while events(hi) > target:
            hi *= 1.5
        lo = hi
        while events(lo) <= target and lo > 0.05:  # down to the first factor with too many events
            lo *= 0.8
        if events(lo) > target:
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if events(mid) <= target:
                    hi = mid
                else:
                    lo = mid
        c = c * hi
    method = methods[0] if len(set(methods)) == 1 else "/".join(sorted(set(methods)))
    ev = count_events(np.any(a > c, axis=1), rows, merge)
    return Thresholds(c=c, m=m, rate_per_h=float(rate_per_h), method=method, hours=hours, events_on_set=ev,
                      smoothing=int(smoothing), merge=int(merge))


# --- scoring -------------------------------------------------------------------------------------------------
def free_mask(rows: Rows, contacts: Sequence[Contact], guard: int) -> np.ndarray:
    """Rows outside every contact and its ``guard`` samples after the end: contact-free."""
    free = np.ones(len(rows), dtype=bool)
    first = rows.row_of()
    for c in contacts:
        if c.clip not in first:
            continue
        a, s0 = first[c.clip]
        lo = a + max(c.start - s0, 0)
        hi = a + max(c.end + guard - s0, 0)
        seg_end = next(b for a0, b in rows.segments() if a0 == a)
        free[lo:min(hi, seg_end)] = False
    return free


def _percentile(x: list[float], q: float) -> float:
    return float(np.percentile(x, q)) if x else float("nan")


def summarise(per: list[dict], contacts: Sequence[Contact], n_joints: int) -> dict:
    """Missed %, delay median/p90 [ms], coverage of pushes [%], smallest detected torques [Nm], per subset."""
    out: dict = {}
    subsets = {"all": lambda c: True}
    for k in ("impulse", "sustained"):
        subsets[k] = lambda c, k=k: c.kind == k
    for p in ("moving", "resting"):
        subsets[p] = lambda c, p=p: c.phase == p
    for name, pick in subsets.items():
        idx = [i for i, c in enumerate(contacts) if pick(c)]
        det = [i for i in idx if per[i]["detected"]]
        delays = [per[i]["delay_ms"] for i in det]
        cov = [per[i]["coverage"] for i in idx if contacts[i].kind == "sustained"]
        out[name] = {"n": len(idx), "detected": len(det),
                     "missed_pct": 100.0 * (1 - len(det) / len(idx)) if idx else float("nan"),
                     "delay_median_ms": _percentile(delays, 50), "delay_p90_ms": _percentile(delays, 90),
                     "coverage_pct": 100.0 * float(np.mean(cov)) if cov else float("nan"),
                     "joint_ok_pct": 100.0 * float(np.mean([per[i]["joint_ok"] for i in det])) if det
                     else float("nan")}
    smallest, reliable = [], []
    for j in range(n_joints):
        mine = [(contacts[i].magnitude_nm, contacts[i].level, per[i]["detected"]) for i in range(len(contacts))
                if contacts[i].joint == j]
        hit = [m for m, _, d in mine if d]
        smallest.append(min(hit) if hit else float("nan"))
        levels = sorted({lv for _, lv, _ in mine})
        rel = float("nan")
        for lv in reversed(levels):  # walk down while every contact at this level and above is detected
            if all(d for _, lv2, d in mine if lv2 == lv):
                rel = min(m for m, lv2, _ in mine if lv2 == lv)
            else:
                break
        reliable.append(rel)
    out["smallest_detected_nm"] = smallest
    out["smallest_reliable_nm"] = reliable
    return out


def score(r: np.ndarray, rows: Rows, contacts: Sequence[Contact], free: np.ndarray, th: Thresholds, grace: int,
          smoothed: bool = False) -> dict:
    """Detection of every contact and the false alarms on the contact-free rows (module docstring)."""
    x = np.asarray(r, float) if smoothed else smooth(r, rows, th.smoothing)
    al = alarms(x, th)
    any_al = al.any(axis=1)
    first = rows.row_of()
    seg_end = {a: b for a, b in rows.segments()}
    per = []
    for c in contacts:
        a, s0 = first[c.clip]
        lo, hi = a + c.start - s0, min(a + c.end + grace - s0, seg_end[a])
        hit = np.flatnonzero(any_al[lo:hi])
        inside = any_al[lo:a + c.end - s0]
        d = {"detected": bool(hit.size), "coverage": float(inside.mean()) if inside.size else 0.0}
        if hit.size:
            k = lo + int(hit[0])
            d["delay_ms"] = 1000.0 * int(hit[0]) / rows.rate_hz
            d["joint_ok"] = bool(al[k, c.joint])
        else:
            d["delay_ms"] = float("nan")
            d["joint_ok"] = False
        per.append(d)
    free_h = float(np.count_nonzero(free)) / rows.rate_hz / 3600.0
    n_fa = count_events(any_al, rows, th.merge, free)
    res = summarise(per, contacts, r.shape[1])
    res["false_alarms"] = n_fa
    res["free_hours"] = free_h
    res["false_alarms_per_h"] = n_fa / free_h if free_h > 0 else float("nan")
    res["per_contact"] = {"detected": [p["detected"] for p in per], "delay_ms": [p["delay_ms"] for p in per],
                          "coverage": [p["coverage"] for p in per], "joint_ok": [p["joint_ok"] for p in per]}
    return res


def roc(r_val: np.ndarray, rows_val: Rows, r_test: np.ndarray, rows_test: Rows, contacts: Sequence[Contact],
        free: np.ndarray, th: Thresholds, factors: Sequence[float], *, grace: int) -> dict:
    """The ROC over a threshold sweep: the per-joint thresholds ``th`` (set on the validation residuals) times each
    factor in ``factors``; per factor the detection rate [%] and the false alarms per hour measured on the test set's
    contact-free rows (and, for reference, on the validation rows the thresholds came from)."""
    xv = smooth(r_val, rows_val, th.smoothing)
    xt = smooth(r_test, rows_test, th.smoothing)
    out: dict = {"factor": [], "false_alarms_per_h": [], "val_false_alarms_per_h": [], "detection_pct": [],
                 "delay_median_ms": [], "detection_pct_impulse": [], "detection_pct_sustained": [],
                 "alarm_time_pct": []}
    free = np.asarray(free, bool)
    for f in factors:
        t = Thresholds(c=th.c * float(f), m=th.m, rate_per_h=float("nan"), method=th.method, hours=th.hours,
                       events_on_set=-1, smoothing=th.smoothing, merge=th.merge)
        s = score(xt, rows_test, contacts, free, t, grace, smoothed=True)
        nv = count_events(np.any(alarms(xv, t), axis=1), rows_val, th.merge)
        out["factor"].append(float(f))
        out["false_alarms_per_h"].append(s["false_alarms_per_h"])
        out["val_false_alarms_per_h"].append(nv / rows_val.hours if rows_val.hours > 0 else float("nan"))
        out["detection_pct"].append(100.0 - s["all"]["missed_pct"])
        out["delay_median_ms"].append(s["all"]["delay_median_ms"])
        out["detection_pct_impulse"].append(100.0 - s["impulse"]["missed_pct"])
        out["detection_pct_sustained"].append(100.0 - s["sustained"]["missed_pct"])
        on = np.any(alarms(xt[free], t), axis=1)
        out["alarm_time_pct"].append(100.0 * float(on.mean()) if on.size else float("nan"))
    return out
