"""One unit of work: fit on the training windows (early stopping on validation), predict the test windows, score.

A unit whose training fails (:class:`learners.convergence.TrainingFailed`, or any exception raised while fitting or
predicting) is never a result: its record has ``status = "failed"`` and the reason, no metrics, and the run goes on
(and exits non-zero at the end). Network units carry their learning curve (``training``) and are ``ok`` only when
the convergence criterion of :mod:`learners.convergence` stopped them; ``not_converged`` otherwise.
"""

from __future__ import annotations

import time
import traceback

import numpy as np

from benchmark import metrics as metrics_mod
from benchmark.config import ConfigError

#: config keys of ``training`` passed to the predictors that take them
TRAINING_KEYS = ("max_epochs", "patience", "min_rel_improvement", "lr", "batch_size", "max_train_windows",
                 "epoch_windows", "lr_schedule", "train_mode", "n_threads", "device")


def predictor_options(cfg: dict, name: str) -> dict:
    """Constructor arguments of predictor ``name`` in this run (training budget where the class takes it)."""
    from learners.registry import REGISTRY

    if name not in REGISTRY:
        raise ConfigError(f"unknown predictor {name!r} in the config; valid: {', '.join(REGISTRY)}")
    cls = REGISTRY[name][0]
    valid = set(cls._param_names())
    opts = {k: v for k, v in cfg["training"].items() if k in valid and k in TRAINING_KEYS}
    over = cfg["predictor_options"].get(name, {})
    bad = sorted(set(over) - valid)
    if bad:
        raise ConfigError(f"predictor_options.{name}: unknown option(s) {bad}; valid: {sorted(valid)}")
    opts.update(over)
    if "max_samples" in valid and "max_samples" not in opts:
        opts["max_samples"] = cfg["training"]["max_identification_samples"]
    return opts


def detection_applies(cfg: dict, unit) -> bool:
    """Is the unit also scored as a contact detector (:mod:`benchmark.stages.detection`)? Main units, first seed."""
    return bool(cfg["detection"]["enabled"]) and unit.group == "main" and unit.seed == cfg["seeds"][0]


def run_unit(runner, unit, data) -> dict:
    """The unit's record: key, status, metrics (not when failed), timings, learning curve, trace."""
    import torch

    from learners.convergence import TrainingFailed
    from learners.registry import make

    cfg = runner.cfg
    opts = predictor_options(cfg, unit.predictor)
    valid = set(type(make(unit.predictor))._param_names())
    if "seed" in valid:
        opts["seed"] = unit.seed
    if "robot" in valid:
        opts["robot"] = runner.robot
    if "progress" in valid:
        opts["progress"] = bool(cfg["training"]["progress"])
    torch.manual_seed(unit.seed)
    rec: dict = {**unit.key(), "n_train": len(data.train), "n_val": len(data.val), "n_test": len(data.test),
                 "simulated": runner.dataset.simulated, "status": "ok"}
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
    rec["metrics"] = metrics_mod.compute_all(pred, data.test.y, data.test.moving)
    if detection_applies(cfg, unit):
        from benchmark.stages import detection as detection_stage

        rec["detection"] = detection_stage.evaluate_unit(runner, unit, pred_obj)
    n_params = getattr(pred_obj, "n_parameters_", None)
    if n_params is not None:
        rec["n_parameters"] = int(n_params)
    tr = cfg["traces"]
    if (unit.group == "main" and unit.split == runner.trace_split and unit.seed == cfg["seeds"][0]
            and unit.predictor in tr["predictors"]):
        sel = np.flatnonzero(data.test.clip_id == 0)[: int(tr["samples"])]
        rec["trace"] = {"pred": pred[sel].tolist(), "y": data.test.y[sel].tolist()}
    return rec
