"""Scoring, apart from fitting: every number of the tables and the report is computed here from a unit's files.

A unit (:mod:`benchmark.stages.units`) fits and predicts; the driver stores what it returns
(:func:`store`: the fitted predictor, the test predictions and targets, content-addressed by
:mod:`benchmark.artifacts`) next to its record. :func:`score_records` then computes, for every unit of the run,
whether it was fitted now or read back from an earlier run:

* the metrics (:func:`benchmark.metrics.compute_all` on the stored predictions and targets),
* the trace (predicted vs measured torque on the first test clip, ``traces`` settings),
* the detection scores (:func:`benchmark.stages.detection.score_unit`) of the unit's residuals on the detection
  windows. Those residuals are stored too (``units/detection/<hash>.json`` + blobs), keyed by the unit and by what
  shapes the injected clips (:func:`benchmark.stages.detection.inputs_ident`); when the detection settings or code
  change they are predicted again by the *stored* predictor (:func:`benchmark.artifacts.load_model`), never refit.
  The scores themselves are kept too (``units/detection/scores/``, keyed by the residuals, every detection setting
  and the detection code), so a rescore for a new metric reads them back.

So neither :mod:`benchmark.metrics` nor the detector is part of a unit's key (:data:`benchmark.cache.UNIT_SOURCES`):
adding a metric or retuning the detector reruns in seconds. A record whose files are missing or do not hash to
their names is discarded and its unit recomputed (:func:`benchmark.artifacts.check`, in
:meth:`benchmark.experiment.Runner.run_units`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from benchmark import artifacts
from benchmark import cache as cache_mod
from benchmark import metrics as metrics_mod
from benchmark.stages.units import OUTPUTS, detection_applies

logger = logging.getLogger(__name__)


def store(ctx, unit, rec: dict) -> dict:
    """Write the outputs a worker returned with ``rec`` (:data:`benchmark.stages.units.OUTPUTS`) and return the
    record that names them (``artifacts``: ``{name: sha256}``). Driver only."""
    rec = dict(rec)
    outs = rec.pop(OUTPUTS, None)
    if outs is None:
        return rec
    out = ctx.out
    arts = {"model": artifacts.put(out, outs["model"], "model")}
    for name in artifacts.UNIT_ARRAYS:
        arts[name] = artifacts.put_array(out, outs[name])
    rec["artifacts"] = arts
    det = outs.get("detection")
    if det is not None:
        save_residuals(ctx, unit, det)
    return rec


# --- detection residuals --------------------------------------------------------------------------------------------
def _residuals_ident(ctx, unit) -> dict:
    from benchmark.stages import detection as detection_stage

    return {"unit": ctx.unit_ident(unit), "inputs": detection_stage.inputs_ident(ctx.cfg)}


def _residuals_path(ctx, unit, ident: dict) -> Path:
    from benchmark.config import config_hash

    return ctx.out / "units" / "detection" / f"{config_hash(ident)}.json"


def save_residuals(ctx, unit, resid: dict) -> None:
    """Store a unit's detection residuals (or their failure) under the key of :func:`_residuals_ident`."""
    ident = _residuals_ident(ctx, unit)
    if "failure" in resid:
        rec = {"failure": resid["failure"], "traceback": resid.get("traceback", "")}
    else:
        rec = {k: None if resid.get(k) is None else artifacts.put_array(ctx.out, resid[k])
               for k in ("val", "test", "push")}
    cache_mod.save_checked(_residuals_path(ctx, unit, ident), ident, rec)


def residuals(ctx, unit, rec: dict) -> dict:
    """The unit's detection residuals: stored ones when whole and of the current detection settings, else
    predicted again by the stored predictor (and stored)."""
    from benchmark.stages import detection as detection_stage

    ident = _residuals_ident(ctx, unit)
    got = cache_mod.load_checked(_residuals_path(ctx, unit, ident), ident)
    if got is not None:
        if "failure" in got:
            return got
        try:
            return {k: None if d is None else artifacts.get_array(ctx.out, d) for k, d in got.items()}
        except artifacts.ArtifactError as exc:
            logger.info(f"detection residuals of {unit.label()}: {exc}; predicting them again")
    logger.info(f"detection: {unit.label()}: residuals on the detection windows from its stored predictor (no refit)")
    try:
        model = artifacts.load_model(ctx.out, rec["artifacts"]["model"])
    except (artifacts.ArtifactError, ValueError) as exc:
        return {"failure": f"the stored predictor does not load: {exc}"}
    resid = detection_stage.unit_residuals(ctx, unit, model)
    save_residuals(ctx, unit, resid)
    return resid


# --- scoring ---------------------------------------------------------------------------------------------------------
def trace(ctx, unit, pred: np.ndarray, y: np.ndarray, clip_id: np.ndarray) -> dict | None:
    """Predicted and measured torque on the first test clip (``traces`` settings: main units of the trace split,
    first seed, listed predictors); None for other units."""
    cfg = ctx.cfg
    tr = cfg["traces"]
    if not (unit.group == "main" and unit.split == ctx.trace_split and unit.seed == cfg["seeds"][0]
            and unit.predictor in tr["predictors"]):
        return None
    sel = np.flatnonzero(clip_id == 0)[: int(tr["samples"])]
    return {"pred": pred[sel].tolist(), "y": y[sel].tolist()}


def score_unit(ctx, unit, rec: dict) -> dict:
    """``rec`` with its metrics, trace and detection scores, computed from its stored files."""
    if rec.get("status") == "failed":
        return rec
    out = dict(rec)
    a = rec["artifacts"]
    pred, y, moving, clip_id = (artifacts.get_array(ctx.out, a[k]) for k in artifacts.UNIT_ARRAYS)
    split = getattr(ctx, "splits", {}).get(unit.noise_scale, {}).get(unit.split)
    if split is not None and split.test_parts:  # each test part scored on its own (benchmark.stages.windows)
        from benchmark.stages.windows import score_parts

        out.update(score_parts(split, pred, y, moving, clip_id))
    else:
        out["metrics"] = metrics_mod.compute_all(pred, y, moving)
    tr = trace(ctx, unit, pred, y, clip_id)
    if tr is not None:
        out["trace"] = tr
    if detection_applies(ctx.cfg, unit):
        out["detection"] = detection_scores(ctx, unit, rec)
    return out


def detection_scores(ctx, unit, rec: dict) -> dict:
    """The unit's detection scores: read back when computed before from the same residuals with the same settings
    and detection code (so a new metric does not rescore the detector), else scored and kept."""
    from benchmark.config import config_hash
    from benchmark.stages import detection as detection_stage

    ident = {"residuals": _residuals_ident(ctx, unit), "settings": detection_stage.detection_config(ctx.cfg),
             "code": cache_mod.code_version(cache_mod.DETECTION_SOURCES), "label": ctx.dataset.label}
    path = ctx.out / "units" / "detection" / "scores" / f"{config_hash(ident)}.json"
    got = cache_mod.load_checked(path, ident)
    if got is not None:
        return got
    res = detection_stage.score_unit(ctx, unit, residuals(ctx, unit, rec))
    cache_mod.save_checked(path, ident, res)
    return res


def score_records(ctx, units: list, records: list[dict]) -> list[dict]:
    """Every unit's record scored (:func:`score_unit`), in the order of ``units``."""
    return [score_unit(ctx, u, r) for u, r in zip(units, records)]
