"""Collision detection as the downstream test of a joint-torque model (:mod:`benchmark.detection`).

A torque model is worth what the contact detector built on it is worth. Per unit (main group, first seed), the
fitted predictor's residual ``r = tau_measured - predicted`` is computed (:func:`unit_residuals`, in the unit's
worker; stored, and computed again by the stored predictor only when :func:`inputs_ident` changes) and scored by
the driver (:func:`score_unit`, from :mod:`benchmark.stages.score`; :func:`evaluate_unit` does both) on

* the split's **contact-free validation** clips (all their windows, targets ``W_max..T-1`` of each clip): the
  per-joint thresholds are set there for ``detection.false_alarms_per_h`` false alarms per hour
  (:func:`benchmark.detection.detector.set_thresholds`), optionally on a causal moving average of ``r``
  (``detection.smoothing_samples``);
* the split's **contact-injected test** clips (:func:`benchmark.detection.contacts.inject`: impulses and sustained
  pushes of several magnitudes on every joint, at rest and in motion, added to the measured torque *before*
  windowing, deterministic by ``detection.contacts.seed``; the same contacts for every predictor of a split): delay
  per contact [ms], missed contacts, false alarms per hour on the contact-free test samples, the smallest detected
  external torque per joint, and an ROC (detection rate vs measured false alarms per hour, thresholds set on the
  validation residuals at the configured rate and scaled by the factors ``detection.roc_factors``).

**The trap.** A forecast predictor reads the measured torque up to ``t``; with a contact that torque holds the
contact, so the prediction follows it within a sample or two (persistence exactly: ``r(t+1) = tau(t+1) - tau(t)``,
the contact's *change*). Its residual shows a push's onset (and release), not the push, and its low MAE says nothing
about detection. Inverse-dynamics predictors and observers on the identified model read no torque and see the whole
contact. The tables put the MAE beside the detection numbers to show it.

Reference rows, scored on the same samples with the same thresholds rule:

* the **generalised-momentum observer** (:mod:`benchmark.detection.observer`) on the LMI + viscous/Coulomb (+ rotor
  inertia) model identified on the split's training clips (zero-phase preprocessing), gain ``detection.observer.
  gain_hz`` (5 Hz): :func:`observer_detection`;
* where the dataset knows the noise-free torque (the twin): the **oracle** residual ``tau_measured - tau_true`` (the
  sensor noise alone), the best any model of the torque could do: :func:`oracle_detection`.

**Real contacts**, recorded and labelled by a dataset (:meth:`benchmark.datasets.base.Dataset.contact_recordings`;
e.g. the UR10e's ``collision/`` runs, :mod:`benchmark.datasets.ur10e_contacts`): with a dataset that has them every
unit's predictor and the observer are also scored on them (detection delay from the labelled onset, false alarms
outside the episodes); otherwise, when ``detection.ur10e_pushes.enabled`` and the dataset the configuration names in
``detection.reference_dataset`` has them, the observer alone is (identified and thresholded on that dataset's
training and validation runs, its label on the rows). The split data, the observer's model, the injection and the
recordings are :mod:`benchmark.stages.detection_data`; the table rows :mod:`benchmark.stages.detection_tables`.

:func:`detection_stage` (after all units) writes ``tables/detection_<split>_<task>.csv|md`` and the real-contact table
``tables/detection_<ContactRecordings.table>.csv|md`` (the UR10e's: ``detection_ur10e_pushes``) and returns the dict
stored in ``results.json`` (``pages`` of :mod:`reports.detection_figures` draws it): the real-contact table under
``contact_recordings``, the detector's own settings the report needs under ``detector``. Every table and figure
carries the dataset's label. Its steps (:func:`_split_step`, :func:`_task_table`, :func:`_contacts_table`) hand over
typed values (:class:`SplitOutcome`, :class:`~benchmark.stages.detection_data.RealContacts`).
"""

from __future__ import annotations

import logging
import math
import traceback
from dataclasses import dataclass

import numpy as np

from benchmark.detection.contacts import Contact
from benchmark.detection.detector import MAX_ALARM_TIME_PCT, Rows, roc, score, set_thresholds, smooth
from benchmark.stages.detection_data import (  # noqa: F401 (re-exported)
    PushData,
    RealContacts,
    SetData,
    SplitData,
    _clean,
    _merge,
    _push_data_of,
    _set_data,
    detection_cache,
    detection_config,
    observer_model,
    reference_contacts,
    run_contacts,
    split_data,
)
from benchmark.stages.detection_tables import _write, matched_point, push_row, table_row  # noqa: F401
from benchmark.stages.windows import max_window, trimmed_windows

logger = logging.getLogger(__name__)


def score_pushes(r: np.ndarray, pd: PushData, th, merge: int, pre_s: float, post_s: float) -> dict:
    """Detection of the labelled pushes and false alarms outside them (thresholds ``th`` set elsewhere)."""
    from benchmark.detection.detector import alarms, event_starts

    x = smooth(r, pd.rows, th.smoothing)
    al = alarms(x, th).any(axis=1)
    t = np.array([pd.clips[int(c)].t[int(s)] for c, s in zip(pd.rows.clip, pd.rows.sample)])
    fname = np.array([pd.files[int(c)] for c in pd.rows.clip])
    outside = np.ones(len(t), dtype=bool)
    for e in pd.episodes + pd.skipped:
        outside &= ~((fname == e.file) & (t >= e.onset_s - pre_s) & (t <= e.end_s + post_s))
    per = []
    for e in pd.episodes:
        win = np.flatnonzero((fname == e.file) & (t >= e.onset_s - e.onset_jitter_s) & (t <= e.end_s))
        hit = win[al[win]]
        per.append({"file": e.file, "onset_s": e.onset_s, "detected": bool(hit.size),
                    "delay_ms": 1000.0 * (t[hit[0]] - e.onset_s) if hit.size else float("nan"),
                    "onset_jitter_ms": 1000.0 * e.onset_jitter_s, "peak_nm": e.peak_nm, "joint": e.joint})
    starts = event_starts(al, pd.rows, merge)
    n_fa = int(np.count_nonzero(outside[starts])) if starts.size else 0
    hours = float(np.count_nonzero(outside)) / pd.rows.rate_hz / 3600.0
    delays = [p["delay_ms"] for p in per if p["detected"]]
    return {"n": len(per), "detected": int(sum(p["detected"] for p in per)),
            "delay_median_ms": float(np.median(delays)) if delays else float("nan"),
            "delay_p90_ms": float(np.percentile(delays, 90)) if delays else float("nan"),
            "false_alarms": n_fa, "free_hours": hours, "false_alarms_per_h": n_fa / hours if hours else float("nan"),
            "skipped": len(pd.skipped), "per_episode": per}


# --- scoring a residual -------------------------------------------------------------------------------------------
def trace_contacts(contacts: list[Contact]) -> list[int]:
    """Indices of the contacts drawn in the residual traces: a sustained push in motion, one at rest, an impulse
    (each at the second-largest level where there is one)."""
    if not contacts:
        return []
    levels = sorted({c.level for c in contacts})
    lv = levels[-2] if len(levels) > 1 else levels[-1]
    out = []
    for kind, phase in (("sustained", "moving"), ("sustained", "resting"), ("impulse", None)):
        cand = [i for i, c in enumerate(contacts) if c.kind == kind and (phase is None or c.phase == phase)]
        best = [i for i in cand if contacts[i].level == lv] or cand
        if best:
            out.append(best[0])
    return out


def _traces(x: np.ndarray, data: SplitData, th, dc: dict) -> list[dict]:
    rows = data.test.rows
    first = rows.row_of()
    out = []
    pre = int(round(dc["trace_pre_s"] * data.rate_hz))
    post = int(round(dc["trace_post_s"] * data.rate_hz))
    for i in trace_contacts(data.injection.contacts):
        c = data.injection.contacts[i]
        a, s0 = first[c.clip]
        lo = max(a, a + c.start - s0 - pre)
        hi = min(a + c.end - s0 + post, a + int(np.count_nonzero(rows.clip == c.clip)))
        j = c.joint
        out.append({"contact": i, "joint": j, "kind": c.kind, "phase": c.phase, "torque_nm": c.torque_nm,
                    "t_s": ((rows.sample[lo:hi] - c.start) / data.rate_hz).tolist(), "r": x[lo:hi, j].tolist(),
                    "tau_ext": data.test.ext[lo:hi, j].tolist(), "threshold_nm": float(th.c[j]),
                    "center_nm": float(th.m[j]), "duration_s": (c.end - c.start) / data.rate_hz})
    return out


def evaluate_residuals(data: SplitData, r_val: np.ndarray, r_test: np.ndarray, dc: dict,
                       r_push: np.ndarray | None = None) -> dict:
    """Thresholds on ``r_val`` at the configured rate, the contacts' detection on ``r_test``, the ROC, the traces,
    and (with ``r_push``) the real contact recordings. Residuals [Nm] on the rows of ``data.val`` / ``data.test``."""
    m = int(dc["smoothing_samples"])
    th = set_thresholds(r_val, data.val.rows, float(dc["false_alarms_per_h"]), smoothing=m, merge=data.merge,
                        min_events=int(dc["min_events"]), tail=dc["tail"])
    xt = smooth(r_test, data.test.rows, m)
    res = score(xt, data.test.rows, data.injection.contacts, data.free, th, data.grace, smoothed=True)
    res["thresholds"] = th.to_dict()
    lo, hi, npts = dc["roc_factors"]
    res["roc"] = roc(r_val, data.val.rows, r_test, data.test.rows, data.injection.contacts, data.free, th,
                     np.geomspace(float(lo), float(hi), int(npts)), grace=data.grace)
    res["traces"] = _traces(xt, data, th, dc)
    res["residual_rms_val_nm"] = np.sqrt(np.mean((r_val - np.median(r_val, axis=0)) ** 2, axis=0)).tolist()
    if r_push is not None and data.pushes is not None:
        pu = dc["ur10e_pushes"]
        res["contact_recordings"] = score_pushes(r_push, data.pushes, th, data.merge, pu["pre_s"], pu["post_s"])
    res["status"] = "ok"
    return res


# --- per unit ---------------------------------------------------------------------------------------------------
def _unit_windows(ctx, unit, data: SplitData):
    """Windows of the validation, injected test and push clips for the unit's task/window/filter (the last key is
    kept on the ctx: units are enumerated data-major)."""
    key = (data.key, unit.task, unit.window, unit.filter)
    cache = detection_cache(ctx)
    if cache.windows is not None and cache.windows[0] == key:
        return cache.windows[1]
    cache.windows = None
    w_max, cut = data.w_max, ctx.dataset.cutoff_hz(ctx.cfg)

    def wins(clips):
        return trimmed_windows(clips, unit.window, unit.task, unit.filter, w_max, cut)

    out = (wins(data.val.clips), wins(data.test.clips),
           wins(data.pushes.clips) if data.pushes is not None else None)
    for ws, sd in ((out[0], data.val), (out[1], data.test)):
        if len(ws) != len(sd.rows) or not np.allclose(ws.y, sd.y, rtol=0, atol=1e-9):
            raise RuntimeError("detection windows are not aligned with the evaluated samples")
    cache.windows = (key, out)
    return out


#: keys of the ``detection`` section that only score residuals: changing them rescores, it predicts nothing again
#: (every other key, e.g. the contacts, decides the injected test clips the predictors are run on)
SCORING_KEYS = ("enabled", "false_alarms_per_h", "merge_s", "grace_s", "min_events", "tail", "roc_factors",
                "trace_pre_s", "trace_post_s", "observer", "reference_dataset")


def inputs_ident(cfg: dict) -> dict:
    """What decides a unit's predictions on the detection windows besides the fitted predictor: the ``detection``
    settings that shape the injected clips and the detection code (:data:`benchmark.cache.DETECTION_SOURCES`)."""
    from benchmark.cache import DETECTION_SOURCES, code_version

    dc = detection_config(cfg)
    return {"settings": {k: v for k, v in dc.items() if k not in SCORING_KEYS},
            "code": code_version(DETECTION_SOURCES)}


def unit_residuals(ctx, unit, pred_obj) -> dict:
    """The fitted predictor's residuals ``measured - predicted`` [Nm] on the unit's detection windows:
    ``{"val", "test", "push"}`` (``push``: None without push recordings), or ``{"failure": reason}``; never raises."""
    try:
        data = split_data(ctx, unit.split, unit.noise_scale)
        wv, wt, wp = _unit_windows(ctx, unit, data)
        out = {"val": wv.y - np.asarray(pred_obj.predict(wv), float),
               "test": wt.y - np.asarray(pred_obj.predict(wt), float),
               "push": None if wp is None else wp.y - np.asarray(pred_obj.predict(wp), float)}
        if not (np.all(np.isfinite(out["val"])) and np.all(np.isfinite(out["test"]))):
            raise FloatingPointError("non-finite predictions on the detection windows")
        return out
    except Exception as exc:  # noqa: BLE001 - a unit's detection failure is recorded, the run goes on
        return {"failure": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=6)}


def score_unit(ctx, unit, resid: dict) -> dict:
    """Detection scores (module docstring) of a unit's residuals on its detection windows (:func:`unit_residuals`);
    a failure is recorded, never raised."""
    if "failure" in resid:
        return {"status": "failed", "failure": resid["failure"], "traceback": resid.get("traceback", "")}
    try:
        dc = detection_config(ctx.cfg)
        data = split_data(ctx, unit.split, unit.noise_scale)
        res = evaluate_residuals(data, resid["val"], resid["test"], dc, resid.get("push"))
        res["label"] = ctx.dataset.label
        return _clean(res)
    except Exception as exc:  # noqa: BLE001 - a unit's detection failure is recorded, the run goes on
        return {"status": "failed", "failure": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=6)}


def evaluate_unit(ctx, unit, pred_obj) -> dict:
    """Detection scores of a fitted predictor: :func:`score_unit` of :func:`unit_residuals`."""
    return score_unit(ctx, unit, unit_residuals(ctx, unit, pred_obj))


# --- reference detectors ------------------------------------------------------------------------------------------
def _observer_model(ctx, split: str, noise_scale: float, oc: dict):
    cache = detection_cache(ctx).models
    key = (noise_scale, split, repr(oc))
    if key not in cache:
        sp = ctx.splits[noise_scale][split]
        cache[key] = observer_model(ctx.robot, sp.train, oc, ctx.dataset.cutoff_hz(ctx.cfg),
                                    ctx.cfg["training"]["max_identification_samples"])
    return cache[key]


def _observer_residual(dyn, sd_clips: list, rows: Rows, gain_hz: float) -> np.ndarray:
    from benchmark.detection.observer import momentum_observer

    out = np.empty((len(rows), sd_clips[0].n_joints))
    for a, b in rows.segments():
        c = sd_clips[int(rows.clip[a])]
        r = momentum_observer(dyn, c.t, c.q, c.qd, c.tau, gain_hz)
        out[a:b] = r[rows.sample[a:b]]
    return out


def observer_detection(ctx, split: str, noise_scale: float | None = None) -> dict:
    """The momentum observer on the model identified on ``split``'s training clips, scored exactly like the
    predictors (same contact-free validation for its thresholds, same injected test samples, same pushes)."""
    from benchmark.detection.observer import dynamics_from_identified

    try:
        dc = detection_config(ctx.cfg)
        oc = dc["observer"]
        s = ctx.base_variant if noise_scale is None else float(noise_scale)
        data = split_data(ctx, split, s)
        model = _observer_model(ctx, split, s, oc)
        dyn = dynamics_from_identified(model)
        g = float(oc["gain_hz"])
        r_val = _observer_residual(dyn, data.val.clips, data.val.rows, g)
        r_test = _observer_residual(dyn, data.test.clips, data.test.rows, g)
        r_push = None if data.pushes is None else _observer_residual(dyn, data.pushes.clips, data.pushes.rows, g)
        res = evaluate_residuals(data, r_val, r_test, dc, r_push)
        res["observer"] = {"gain_hz": g, "K_per_s": 2 * math.pi * g, "model": dyn.description,
                           "identified_samples": model.n_samples, "rate_hz": data.rate_hz,
                           "a_per_step": math.exp(-2 * math.pi * g / data.rate_hz)}
        res["label"] = ctx.dataset.label
        return _clean(res)
    except Exception as exc:  # noqa: BLE001 - reported in the table, the stage goes on
        return {"status": "failed", "failure": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=6)}


def oracle_detection(ctx, split: str, noise_scale: float | None = None) -> dict | None:
    """The residual ``tau_measured - tau_true`` (sensor noise and the contacts only) where the dataset knows the
    noise-free torque; None elsewhere."""
    dc = detection_config(ctx.cfg)
    data = split_data(ctx, split, noise_scale)
    if data.val.true is None or data.test.true is None:
        return None
    res = evaluate_residuals(data, data.val.y - data.val.true, data.test.y - data.test.true, dc)
    res["label"] = ctx.dataset.label
    return _clean(res)


def reference_observer_detection(ctx, dc: dict) -> tuple[RealContacts, dict] | None:
    """The observer alone on the contact recordings of the dataset ``detection.reference_dataset`` names, when the
    run's dataset has none (that dataset's label on every row): identified on that dataset's default split's
    training runs, thresholds on its validation runs, the run's false-alarm rate, at that dataset's rate.
    ``(the recordings, the result)``; None when disabled, unnamed or the data are absent."""
    from benchmark.detection.observer import dynamics_from_identified

    if run_contacts(ctx) is not None:
        return None
    ref = reference_contacts(ctx.cfg, dc)
    if ref is None:
        return None
    ds, contacts = ref
    cfg = ctx.cfg
    try:
        rate = ds.rate_hz(cfg)
        splits, _ = ds.load(cfg, ds.base_variant(cfg))
        sp = splits[ds.default_split(cfg)]
        w_max = max_window(cfg)
        oc = dc["observer"]
        model = observer_model(ds.robot(cfg), sp.train, oc, ds.cutoff_hz(cfg),
                               cfg["training"]["max_identification_samples"])
        dyn = dynamics_from_identified(model)
        val = _set_data(list(sp.val), w_max, rate, lambda c: None)
        pd = _push_data_of(contacts.recordings, rate, w_max)
        g = float(oc["gain_hz"])
        r_val = _observer_residual(dyn, val.clips, val.rows, g)
        merge = max(int(round(dc["merge_s"] * rate)), 1)
        th = set_thresholds(r_val, val.rows, float(dc["false_alarms_per_h"]), smoothing=int(dc["smoothing_samples"]),
                            merge=merge, min_events=int(dc["min_events"]), tail=dc["tail"])
        r_push = _observer_residual(dyn, pd.clips, pd.rows, g)
        res = score_pushes(r_push, pd, th, merge, dc["ur10e_pushes"]["pre_s"], dc["ur10e_pushes"]["post_s"])
        res["thresholds"] = th.to_dict()
        res["observer"] = {"gain_hz": g, "model": dyn.description, "rate_hz": rate}
        res["labels"] = pd.labels
        res["label"] = ds.label
        res["status"] = "ok"
        return contacts, _clean(res)
    except Exception as exc:  # noqa: BLE001
        return contacts, {"status": "failed", "failure": f"{type(exc).__name__}: {exc}", "label": ds.label}


# --- the stage ----------------------------------------------------------------------------------------------------
#: the row names of the reference detectors in the tables
OBSERVER_ROW = "momentum observer"
ORACLE_ROW = "oracle (noise-free torque)"


def detector_settings() -> dict:
    """The detector's own settings (not configurable) that the report reads from ``results.json``: ROC points with
    the alarm on for more than ``max_alarm_time_pct`` % of the contact-free time are left out."""
    return {"max_alarm_time_pct": MAX_ALARM_TIME_PCT}


@dataclass(frozen=True)
class SplitOutcome:
    """What the step of one split (:func:`_split_step`) hands to the stage: the split's ``results.json`` entry, its
    tables, and its rows and results of the real-contact table."""

    summary: dict
    tables: list
    push_rows: list
    push_results: dict


def _main_records(ctx, records: list[dict]) -> tuple[list[dict], list[str]]:
    """The records the tables show (main group, first seed, base noise scale, the run's window) and the units of
    them without detection scores that did not fail."""
    cfg = ctx.cfg
    recs = [r for r in records if r.get("group") == "main" and r.get("seed") == cfg["seeds"][0]
            and r.get("noise_scale") == ctx.base_variant and r.get("window") == cfg["window"]]
    missing = [f"{r['split']}/{r['task']}/{r['predictor']}" for r in recs
               if "detection" not in r and r.get("status") != "failed"]
    return recs, missing


def _task_table(ctx, split: str, task: str, mine: list[dict], refs: tuple, sd: dict, n_joints: int,
                n_contacts: int, rate: float) -> tuple[dict, dict] | None:
    """The table of one split and task (its predictors' records ``mine``, then the reference detectors ``refs``:
    ``(row name, result or None)``), written; ``(its entry in results' tables, its entry in the split's tasks)``,
    None without rows."""
    import pandas as pd

    matched = sd["matched_rate_per_h"]
    rows, rocs, traces = [], {}, {}
    for r in mine:
        det = r["detection"]
        mae = (r.get("metrics") or {}).get("all", {}).get("sum_mae")
        note = "" if r.get("status", "ok") == "ok" else str(r.get("status")).replace("_", " ")
        rows.append(table_row(r["predictor"], det, n_joints, mae, matched_rate=matched, note=note))
        if det.get("status") == "ok":
            rocs[r["predictor"]], traces[r["predictor"]] = det["roc"], det["traces"]
    for name, det in refs:
        if det is not None:
            rows.append(table_row(name, det, n_joints, None, "reference", matched_rate=matched))
            if det.get("status") == "ok":
                rocs[name], traces[name] = det["roc"], det["traces"]
    if not rows:
        return None
    caption = (f"Collision detection, {split}, {task.replace('_', ' ')} task, thresholds for {rate:g} false "
               f"alarm(s)/h set on the contact-free validation clips ({sd['val_hours'] * 60:.1f} min); "
               f"{n_contacts} injected contacts, {sd['test_free_hours'] * 60:.1f} min contact-free "
               f"test time; delays over detected contacts; 'detected @ <= {matched:.3g} FA/h measured': the "
               "best point of the ROC whose false-alarm rate measured on the test set is at most the target or "
               "one false alarm in the contact-free test time, whichever is larger (matched false alarms); "
               f"min Jj = smallest torque from which every contact on joint j is detected — {ctx.dataset.label}")
    stem = ctx.out / "tables" / f"detection_{split}_{task}"
    files = _write(pd.DataFrame(rows).fillna(""), stem, caption)
    entry = {"split": split, "task": task, "csv": str(stem.with_suffix(".csv").relative_to(ctx.out)),
             "caption": caption, "files": files}
    return entry, {"rows": rows, "roc": rocs, "traces": traces, "caption": caption}


def _split_step(ctx, split: str, recs: list[dict], dc: dict) -> SplitOutcome:
    """One split: the reference detectors scored, the split's summary, a table per task, the real-contact rows."""
    s0 = ctx.base_variant
    data = split_data(ctx, split, s0)
    obs = observer_detection(ctx, split, s0) if dc["observer"]["enabled"] else None
    orc = oracle_detection(ctx, split, s0)
    inj = data.injection
    sd: dict = {"contacts": [c.to_dict() for c in inj.contacts], "scale_nm": inj.scale_nm.tolist(),
                "n_replicas": inj.n_replicas, "n_dropped": inj.n_dropped, "rate_hz": data.rate_hz,
                "guard_samples": data.guard, "grace_samples": data.grace, "merge_samples": data.merge,
                "val_hours": data.val.rows.hours, "test_free_hours": float(np.count_nonzero(data.free))
                / data.rate_hz / 3600.0, "observer": obs, "oracle": orc, "tasks": {}}
    tables, push_rows, push_results = [], [], {}
    if obs is not None and obs.get("status") == "ok" and "contact_recordings" in obs:
        push_results["observer"] = obs["contact_recordings"]
        push_rows.append({**push_row(OBSERVER_ROW, obs["contact_recordings"], "reference"), "split": split})
    rate = float(dc["false_alarms_per_h"])
    sd["matched_rate_per_h"] = max(rate, 1.0 / sd["test_free_hours"]) if sd["test_free_hours"] > 0 else rate
    for task in ctx.cfg["tasks"]:
        mine = sorted((r for r in recs if r["split"] == split and r["task"] == task and "detection" in r),
                      key=lambda r: r["predictor"])
        for r in mine:
            det = r["detection"]
            if det.get("status") == "ok" and "contact_recordings" in det:
                push_results.setdefault(task, {})[r["predictor"]] = det["contact_recordings"]
                push_rows.append({**push_row(r["predictor"], det["contact_recordings"], task), "split": split})
        done = _task_table(ctx, split, task, mine, ((OBSERVER_ROW, obs), (ORACLE_ROW, orc)), sd,
                           data.test.y.shape[1], len(inj.contacts), rate)
        if done is not None:
            tables.append(done[0])
            sd["tasks"][task] = done[1]
    return SplitOutcome(summary=sd, tables=tables, push_rows=push_rows, push_results=push_results)


def _contacts_table(ctx, rows: list[dict], results: dict, source: RealContacts, labels: dict | None) -> dict:
    """The real-contact table (the recordings of ``source``, its label on it), written; its ``results.json``
    entry."""
    import pandas as pd

    rec = source.recordings
    caption = (f"Detection of {rec.title}, thresholds as in the contact tables; delay from the labelled onset; "
               f"false alarms outside the episodes — {source.label}")
    stem = ctx.out / "tables" / f"detection_{rec.table}"
    files = _write(pd.DataFrame(rows).fillna(""), stem, caption)
    return {"rows": rows, "results": results, "caption": caption, "label": source.label, "labels": labels,
            "csv": str(stem.with_suffix(".csv").relative_to(ctx.out)), "files": files, "dataset": source.dataset}


def detection_stage(ctx, records: list[dict]) -> dict:
    """Tables per split and task (predictors, observer, oracle) from the scored ``records`` (their ``detection``
    scores), the real-contact table; the results.json entry (the report's detection pages)."""
    dc = detection_config(ctx.cfg)
    recs, missing = _main_records(ctx, records)
    out: dict = {"label": ctx.dataset.label, "simulated": bool(ctx.dataset.simulated), "config": dc, "splits": {},
                 "tables": [], "missing": missing, "false_alarms_per_h": float(dc["false_alarms_per_h"]),
                 "detector": detector_settings()}
    push_rows: list[dict] = []
    push_results: dict = {}
    for split in ctx.dataset.split_names(ctx.cfg):
        step = _split_step(ctx, split, recs, dc)
        out["splits"][split] = step.summary
        out["tables"] += step.tables
        push_rows += step.push_rows
        if step.push_results:
            push_results[split] = step.push_results
    source = run_contacts(ctx)
    labels = None if source is None else source.pushes.labels
    ref = reference_observer_detection(ctx, dc)
    if ref is not None:
        source, standalone = ref
        labels = standalone.get("labels")
        push_results["standalone_observer"] = standalone
        push_rows.append({**push_row(source.recordings.reference_row, standalone, "reference"),
                          "split": source.recordings.reference_runs})
    if push_rows and source is not None:
        out["contact_recordings"] = _contacts_table(ctx, push_rows, push_results, source, labels)
    return _clean(out)
