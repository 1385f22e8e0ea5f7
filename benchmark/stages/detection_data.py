"""The data the detection stage scores on (:mod:`benchmark.stages.detection`): per split the contact-free validation
clips and the contact-injected test clips, aligned with the evaluated samples; the dataset's real contact recordings;
the run's ``detection`` settings.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from benchmark.detection.contacts import ContactSpec, Injection, inject
from benchmark.detection.detector import Rows, free_mask
from benchmark.stages.windows import max_window

logger = logging.getLogger(__name__)


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k in out and isinstance(out[k], dict) and isinstance(v, dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def detection_config(cfg: dict) -> dict:
    """The run's ``detection`` section (a copy). Its defaults have one place, :mod:`benchmark.config_schema` (keys
    documented in the generated ``benchmark/profiles/README.md``), under every configuration
    :func:`benchmark.config.load` builds, so every key is present."""
    return copy.deepcopy(cfg["detection"])


def _clean(obj):
    """JSON-able copy: numpy to Python, NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    return obj


# --- the data of a split: contact-free validation, contact-injected test --------------------------------------------
@dataclass
class SetData:
    """Evaluated samples (targets ``W_max..T-1`` of each clip) of a list of clips."""

    clips: list
    rows: Rows
    y: np.ndarray  # (B, n) measured torque [Nm] (contacts included)
    true: np.ndarray | None  # (B, n) noise-free contact-free torque [Nm] (simulator only)
    ext: np.ndarray  # (B, n) injected external torque [Nm] (0 on validation)
    moving: np.ndarray  # (B,) bool


@dataclass
class SplitData:
    """Everything the detection scores of one split need apart from a predictor."""

    key: tuple
    val: SetData
    test: SetData
    injection: Injection
    free: np.ndarray  # (B_test,) contact-free rows
    rate_hz: float
    w_max: int
    guard: int
    grace: int
    merge: int
    pushes: PushData | None = None


@dataclass
class PushData:
    """UR10e push recordings at the run's rate, their labels and evaluated rows (MEASURED)."""

    clips: list
    rows: Rows
    y: np.ndarray
    episodes: list  # PushEpisode, those with the onset inside the evaluated samples
    skipped: list  # PushEpisode before the first evaluated sample
    files: list[str]
    labels: dict = field(default_factory=dict)  # PushLabels.to_dict()


def _set_data(clips: list, w_max: int, rate_hz: float, true_of) -> SetData:
    from benchmark.data.motion import moving_mask

    cl, sm, ys, tr, ex, mv = [], [], [], [], [], []
    have_true = True
    for k, c in enumerate(clips):
        T = len(c)
        if T <= w_max:
            continue
        s = np.arange(w_max, T)
        cl.append(np.full(s.size, k, dtype=np.int64))
        sm.append(s)
        ys.append(np.asarray(c.tau, float)[w_max:])
        t = true_of(c)
        have_true = have_true and t is not None
        tr.append(None if t is None else np.asarray(t, float)[w_max:])
        e = c.extra.get("tau_ext")
        ex.append(np.zeros_like(ys[-1]) if e is None else np.asarray(e, float)[w_max:])
        mv.append(moving_mask(np.asarray(c.qd, float))[w_max:])
    rows = Rows(clip=np.concatenate(cl), sample=np.concatenate(sm), rate_hz=rate_hz)
    return SetData(clips=clips, rows=rows, y=np.concatenate(ys), true=np.concatenate(tr) if have_true else None,
                   ext=np.concatenate(ex), moving=np.concatenate(mv))


def split_data(ctx, split: str, noise_scale: float | None = None) -> SplitData:
    """The contact-free validation and contact-injected test data of ``split`` (cached on the ctx)."""
    cfg = ctx.cfg
    dc = detection_config(cfg)
    s = ctx.base_variant if noise_scale is None else float(noise_scale)
    key = (s, split, repr(dc))
    cache = ctx.memo.setdefault("detection_splits", {})
    if key in cache:
        return cache[key]
    sp = ctx.splits[s][split]
    rate = float(ctx.dataset.rate_hz(cfg))
    w_max = max_window(cfg)
    m = int(dc["smoothing_samples"])
    guard = max(int(round(dc["guard_s"] * rate)), w_max + m)
    grace = max(int(round(dc["grace_s"] * rate)), 1)
    merge = max(int(round(dc["merge_s"] * rate)), 1)
    spec = ContactSpec.from_config(dc["contacts"])
    gain = getattr(ctx.robot, "drive_gain", None)
    inj = inject(list(sp.test), spec, rate, first=w_max + int(round(spec.gap_s[0] * rate)), guard=guard,
                 gain=gain)
    true_of = ctx.dataset.noise_free_torque
    val = _set_data(list(sp.val), w_max, rate, true_of)
    test = _set_data(inj.clips, w_max, rate, true_of)
    free = free_mask(test.rows, inj.contacts, guard)
    data = SplitData(key=key, val=val, test=test, injection=inj, free=free, rate_hz=rate, w_max=w_max, guard=guard,
                     grace=grace, merge=merge)
    data.pushes = _push_data(ctx, rate, w_max)
    cache[key] = data
    return data


# --- real contact recordings ---------------------------------------------------------------------------------------
#: the dataset whose contact recordings the observer alone is scored on when the run's dataset has none
REFERENCE_CONTACTS = "ur10e"


def _contacts(ctx):
    """The run's dataset's contact recordings at the run's rate (:meth:`~benchmark.datasets.base.Dataset.
    contact_recordings`), loaded once; None when it has none or ``detection.ur10e_pushes`` is disabled."""
    if not detection_config(ctx.cfg)["ur10e_pushes"]["enabled"]:
        return None
    memo = ctx.memo.setdefault("contact_recordings", {})
    if "run" not in memo:
        memo["run"] = ctx.dataset.contact_recordings(ctx.cfg, ctx.dataset.rate_hz(ctx.cfg))
    return memo["run"]


def _push_data_of(rec, rate_hz: float, w_max: int) -> PushData:
    """:class:`PushData` of contact recordings: the evaluated rows, and the labelled episodes whose onset (less
    its jitter) comes after the first full window (the others are listed as skipped)."""
    clips = list(rec.clips)
    sd = _set_data(clips, w_max, rate_hz, lambda c: None)
    eps, skipped = [], []
    for e in rec.labels.episodes:
        k = rec.files.index(e.file)
        (eps if e.onset_s - e.onset_jitter_s >= clips[k].t[w_max] else skipped).append(e)
    return PushData(clips=clips, rows=sd.rows, y=sd.y, episodes=eps, skipped=skipped, files=list(rec.files),
                    labels=rec.labels.to_dict())


def _push_data(ctx, rate_hz: float, w_max: int) -> PushData | None:
    rec = _contacts(ctx)
    if rec is None:
        return None
    cache = ctx.memo.setdefault("detection_pushes", {})
    key = (rate_hz, w_max)
    if key not in cache:
        cache[key] = _push_data_of(rec, rate_hz, w_max)
    return cache[key]
