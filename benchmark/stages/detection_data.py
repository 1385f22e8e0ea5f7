"""The data the detection stage scores on (:mod:`benchmark.stages.detection`): per split the contact-free validation
clips and the contact-injected test clips, aligned with the evaluated samples; the observer's model identified on a
split's training clips (:func:`observer_model`: the detector library only takes an identified model); the real
contact recordings a dataset hands over (:meth:`~benchmark.datasets.base.Dataset.contact_recordings`): the run's
dataset's (:func:`run_contacts`), or those of the dataset the configuration names for the observer-only reference
row (``detection.reference_dataset``: :func:`reference_contacts`); the run's ``detection`` settings.

Steps hand these over as typed values (:class:`SplitData`, :class:`RealContacts`); what is kept between calls in one
process (:class:`DetectionCache`, on the context) is a cache only, recomputed from its key when absent.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from benchmark.datasets.base import ContactRecordings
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


@dataclass
class DetectionCache:
    """What the detection stage keeps between calls in one process (each entry recomputed from its key when
    absent; never pickled with the context): split data, the last unit's windows, the observer models, the run's
    contact recordings."""

    splits: dict = field(default_factory=dict)  # (noise scale, split, settings) -> SplitData
    windows: tuple | None = None  # (key, windows) of the last unit (units are enumerated data-major)
    models: dict = field(default_factory=dict)  # (noise scale, split, observer settings) -> IdentifiedModel
    contacts: dict = field(default_factory=dict)  # (rate, w_max) -> RealContacts | None


def detection_cache(ctx) -> DetectionCache:
    """The context's :class:`DetectionCache` (created on first use)."""
    return ctx.memo.setdefault("detection", DetectionCache())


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
    """Real contact recordings at the rate they are scored at, their labels and evaluated rows."""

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
    cache = detection_cache(ctx).splits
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
    contacts = run_contacts(ctx)
    data.pushes = None if contacts is None else contacts.pushes
    cache[key] = data
    return data


# --- the observer's model -------------------------------------------------------------------------------------------
def observer_model(robot, clips: list, oc: dict, cutoff_hz: float, max_samples: int | None = None, seed: int = 0):
    """The model of the momentum observer (:mod:`benchmark.detection.observer` takes it identified): the
    ``detection.observer`` method, friction and rotor inertia ``oc`` identified on raw ``clips`` (each prepared with
    the zero-phase filter at ``cutoff_hz`` [Hz]); at most ``max_samples`` samples, a seeded random subset. Returns
    the :class:`identification.identify.IdentifiedModel`."""
    from benchmark.data.preprocess import prepare
    from identification.identify import identify

    preps = [prepare(c, filter="zero_phase", cutoff_hz=cutoff_hz) for c in clips]
    q, qd, qdd, tau = (np.concatenate([getattr(p, a) for p in preps]) for a in ("q", "qd", "qdd", "tau"))
    if max_samples is not None and q.shape[0] > max_samples:
        idx = np.sort(np.random.default_rng(seed).choice(q.shape[0], size=int(max_samples), replace=False))
        q, qd, qdd, tau = q[idx], qd[idx], qdd[idx], tau[idx]
    return identify(robot, q, qd, qdd, tau, method=oc["method"], friction=oc["friction"],
                    rotor_inertia=bool(oc["rotor_inertia"]))


# --- real contact recordings ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RealContacts:
    """Real contact recordings as the dataset ``dataset`` hands them over (:class:`~benchmark.datasets.base.
    ContactRecordings`: clips, labels, how the tables name them), with the data's label and, for the run's own
    dataset, their evaluated rows at the run's rate (``pushes``; None for a reference dataset's, prepared where they
    are scored)."""

    dataset: str
    label: str
    recordings: ContactRecordings
    pushes: PushData | None = None


def run_contacts(ctx) -> RealContacts | None:
    """The run's dataset's contact recordings at the run's rate, prepared once per process; None when it has none
    or ``detection.ur10e_pushes`` is disabled."""
    if not detection_config(ctx.cfg)["ur10e_pushes"]["enabled"]:
        return None
    rate, w_max = float(ctx.dataset.rate_hz(ctx.cfg)), max_window(ctx.cfg)
    cache = detection_cache(ctx).contacts
    if (rate, w_max) not in cache:
        rec = ctx.dataset.contact_recordings(ctx.cfg, rate)
        cache[(rate, w_max)] = None if rec is None else RealContacts(
            dataset=ctx.dataset.name, label=ctx.dataset.label, recordings=rec, pushes=_push_data_of(rec, rate, w_max))
    return cache[(rate, w_max)]


def reference_contacts(cfg: dict, dc: dict):
    """``(dataset plugin, RealContacts at that dataset's rate)`` of the dataset ``detection.reference_dataset``
    names, for the observer-only reference row of a run whose dataset has no recordings of its own; None when the
    name is empty, ``detection.ur10e_pushes`` is disabled, or that dataset's data are absent."""
    from benchmark import datasets

    name = dc["reference_dataset"]
    if not name or not dc["ur10e_pushes"]["enabled"]:
        return None
    ds = datasets.get(name)
    try:
        rec = ds.contact_recordings(cfg, ds.rate_hz(cfg))
    except FileNotFoundError:
        return None
    if rec is None:
        return None
    return ds, RealContacts(dataset=ds.name, label=ds.label, recordings=rec)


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
