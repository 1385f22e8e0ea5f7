"""One unit of work: fit on the training windows (early stopping on validation), predict the test windows.

The unit returns its fitted predictor and its predictions; the driver stores them (:mod:`benchmark.artifacts`) and
scores them (:mod:`benchmark.stages.score`), so the metrics and the detector are not part of a unit's key.

A unit whose training fails (:class:`learners.convergence.TrainingFailed`, or any exception raised while fitting or
predicting) is never a result: its record has ``status = "failed"`` and the reason, no metrics, and the run goes on
(and exits non-zero at the end). Network units carry their learning curve (``training``) and are ``ok`` only when
the convergence criterion of :mod:`learners.convergence` stopped them; ``not_converged`` otherwise.
"""

from __future__ import annotations

import time
import traceback

import numpy as np

from benchmark.artifacts import model_bytes
from benchmark.config_schema import LIBRARY_TRAINING_KEYS, check_predictor_options

#: the key of a worker's record holding the unit's outputs (arrays, predictor bytes) for the driver to store
OUTPUTS = "_outputs"

#: ``training`` keys given to networks but outside a unit's key (they change no result)
OUTSIDE_KEY = ("progress",)
#: config keys of ``training`` that are :class:`learners.training.Training` fields and change results (so part of
#: a unit's key): :data:`benchmark.config_schema.LIBRARY_TRAINING_KEYS` but :data:`OUTSIDE_KEY`
TRAINING_KEYS = tuple(k for k in LIBRARY_TRAINING_KEYS if k not in OUTSIDE_KEY)


def predictor_options(cfg: dict, name: str) -> dict:
    """Options of predictor ``name`` in this run, flat (JSON, part of the unit key): for a network (class tag
    ``is_network``) the ``training`` settings, for a physics predictor (``needs_robot``) the identification budget
    ``max_samples``, then ``predictor_options.<name>``. :func:`learners.registry.make` maps the flat training
    settings onto the predictor's :class:`learners.training.Training`."""
    from learners.registry import REGISTRY

    over = cfg["predictor_options"].get(name, {})
    check_predictor_options(name, over)  # the one check (benchmark.config.validate runs it on the section)
    cls = REGISTRY[name][0]
    opts = {k: cfg["training"][k] for k in TRAINING_KEYS} if cls.is_network else {}
    opts.update(over)
    if cls.needs_robot and "max_samples" not in opts:
        opts["max_samples"] = cfg["training"]["max_identification_samples"]
    return opts


def detection_applies(cfg: dict, unit) -> bool:
    """Is the unit also scored as a contact detector (:mod:`benchmark.stages.detection`)? Main units, first seed."""
    return bool(cfg["detection"]["enabled"]) and unit.group == "main" and unit.seed == cfg["seeds"][0]


def run_unit(ctx, unit, data) -> dict:
    """The unit's record: key, status, timings, learning curve, and (not when failed) under :data:`OUTPUTS` the
    fitted predictor (safe-format bytes), the test predictions and targets, and the detection residuals where
    :func:`detection_applies`. Scoring is not done here (:mod:`benchmark.stages.score`)."""
    from learners.convergence import TrainingFailed
    from learners.registry import REGISTRY, make

    cfg = ctx.cfg
    opts = predictor_options(cfg, unit.predictor)
    cls = REGISTRY[unit.predictor][0]
    if "seed" in cls._param_names():  # the seed parameter (scikit-learn's random_state); fit scopes it
        opts["seed"] = unit.seed
    if cls.needs_robot:
        opts["robot"] = ctx.robot
    if cls.is_network:
        opts["progress"] = bool(cfg["training"]["progress"])
    rec: dict = {**unit.key(), "family": cls.family, "n_train": len(data.train), "n_val": len(data.val),
                 "n_test": len(data.test), "simulated": ctx.dataset.simulated, "status": "ok"}
    pred_obj = make(unit.predictor, **opts)
    t0 = time.perf_counter()
    try:
        pred_obj.fit(data.train, data.val)
        rec["fit_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        pred = pred_obj.predict(data.test)
        rec["predict_s"] = time.perf_counter() - t0
        if not np.all(np.isfinite(pred)):
            raise FloatingPointError("non-finite predictions on the test windows")
        std_of = getattr(pred_obj, "predict_std", None)  # a predictive std [Nm] (the GP compositions)
        std = std_of(data.test) if callable(std_of) else None
        if std is not None:  # per joint: mean std and the share of test samples inside the 95 % interval
            rec["predictive"] = {"mean_std": np.mean(std, axis=0).tolist(),
                                 "coverage_95": np.mean(np.abs(pred - data.test.y) <= 1.959964 * std, axis=0).tolist()}
    except TrainingFailed as exc:
        rec.update(status="failed", failure=f"training failed: {exc.reason}", fit_s=time.perf_counter() - t0,
                   training=exc.report.to_dict())
        return rec
    except Exception as exc:  # noqa: BLE001 - a unit's failure is recorded, the run goes on
        rec.update(status="failed", failure=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=6), fit_s=time.perf_counter() - t0)
        return rec
    training = getattr(pred_obj, "training_", None)
    if training is not None:
        rec["training"] = training
        rec["status"] = training["status"]
    n_params = getattr(pred_obj, "n_parameters_", None)
    if n_params is not None:
        rec["n_parameters"] = int(n_params)
    try:
        model = model_bytes(pred_obj)
    except Exception as exc:  # noqa: BLE001 - a result must be storable (and rescorable): else it is none
        rec.update(status="failed", failure=f"the fitted predictor cannot be stored: {type(exc).__name__}: {exc}")
        return rec
    # what the driver stores (benchmark.artifacts) and scores from (benchmark.stages.score); never in the record
    rec[OUTPUTS] = {"model": model, "pred": np.asarray(pred, dtype=float), "y": data.test.y,
                    "moving": data.test.moving, "clip_id": data.test.clip_id}
    if detection_applies(cfg, unit):
        from benchmark.stages import detection as detection_stage

        rec[OUTPUTS]["detection"] = detection_stage.unit_residuals(ctx, unit, pred_obj)
    return rec
