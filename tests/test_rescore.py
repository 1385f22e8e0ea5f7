"""Fitting apart from scoring: a finished run rescores from its stored predictor and predictions, refitting nothing;
a tampered or missing predictions file is detected and its unit recomputed (SIMULATED twin, tiny run)."""

from __future__ import annotations

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from benchmark import artifacts, executors, tables
from benchmark import metrics as metrics_mod
from benchmark.experiment import Runner, enumerate_units
from tests.test_run_integrity import tiny_cfg

EXTRA = ("detection.enabled=true", "detection.ur10e_pushes.enabled=false", "detection.observer.enabled=false",
         'predictors={"forecast": ["persistence", "arx_inc"], "forecast_planned": ["persistence"], '
         '"inverse_dynamics": ["arx"]}')


def cfg(*more: str) -> dict:
    return tiny_cfg(*EXTRA, *more)


@pytest.fixture(autouse=True)
def no_pdf(monkeypatch):
    """The report is drawn from results.json (tests/test_report.py); here only the numbers matter."""
    import reports.build

    monkeypatch.setattr(reports.build, "build", lambda out: out / "benchmark.pdf")


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny run (its folder is copied by each test that changes it)."""
    import reports.build

    out = tmp_path_factory.mktemp("run") / "out"
    mp = pytest.MonkeyPatch()
    mp.setattr(reports.build, "build", lambda o: o / "benchmark.pdf")
    try:
        r = Runner(cfg(), out)
        r.run()
    finally:
        mp.undo()
    assert r.n_cached == 0 and r.n_failed == 0
    return out


def _copy(finished, tmp_path):
    dst = tmp_path / "out"
    shutil.copytree(finished, dst)
    return dst


def _no_fit(monkeypatch):
    def refuse(ctx, unit):
        raise AssertionError(f"unit {unit.label()} was refit")

    monkeypatch.setattr(executors, "compute", refuse)


def _rerun(out, *more: str, logs=None) -> tuple[Runner, object, dict]:
    r = Runner(cfg(*more), out)
    r.run()
    return r, logs, json.loads((out / "results.json").read_text())


def test_a_new_metric_rescores_without_refitting(finished, tmp_path, monkeypatch) -> None:
    out = _copy(finished, tmp_path)
    before = {p.name: p.read_text() for p in (out / "tables").glob("table_*.csv")}
    plain = metrics_mod.compute

    def with_max(pred, target, max_op=None):
        d = plain(pred, target, max_op).to_dict()
        d["max_abs_err"] = np.max(np.abs(np.asarray(pred) - np.asarray(target)), axis=0).tolist()
        return SimpleNamespace(to_dict=lambda: d, **d)

    monkeypatch.setattr(metrics_mod, "compute", with_max)  # compute_all and the noise floors use it
    monkeypatch.setitem(tables.METRICS, "max_err", tables.MetricSpec(lambda m: m["max_abs_err"], "max |e| J{j} [Nm]",
                                                                     per_joint=True))
    _no_fit(monkeypatch)
    from benchmark.stages import detection as detection_stage

    def no_rescore(*a):
        raise AssertionError("the detector was rescored for a new metric")

    monkeypatch.setattr(detection_stage, "score_unit", no_rescore)  # its scores are read back
    r, _, res = _rerun(out)
    units = enumerate_units(r.cfg)
    assert r.n_cached == len(units) and r.n_failed == 0  # every unit read back, none refit
    agg = pd.read_csv(out / "aggregate.csv")
    assert "max_err1" in agg.columns
    # the oracle: the largest error of the stored predictions, recomputed here from the files
    for rec in res["records"]:
        a = rec["artifacts"]
        err = np.abs(artifacts.get_array(out, a["pred"]) - artifacts.get_array(out, a["y"]))
        row = agg[(agg.predictor == rec["predictor"]) & (agg.task == rec["task"])].iloc[0]
        assert row["max_err1"] == pytest.approx(err[:, 0].max(), rel=1e-12)
    after = {p.name: p.read_text() for p in (out / "tables").glob("table_*.csv")}
    assert after.keys() == before.keys()
    for name, text in after.items():
        assert "max |e| J1 [Nm]" in text.splitlines()[0]
        old, new = pd.read_csv(pd.io.common.StringIO(before[name])), pd.read_csv(pd.io.common.StringIO(text))
        assert new[old.columns].equals(old)  # every earlier column unchanged


def test_a_detector_change_rescores_without_refitting(finished, tmp_path, monkeypatch, logs) -> None:
    out = _copy(finished, tmp_path)
    ref = json.loads((out / "results.json").read_text())
    _no_fit(monkeypatch)
    # a scoring setting: residuals are read back and rescored, nothing is predicted again
    r, logs, res = _rerun(out, "detection.false_alarms_per_h=5.0", logs=logs)
    assert r.n_cached == len(res["records"])
    assert not any("from its stored predictor" in m for m in logs)
    det = [x["detection"] for x in res["records"] if "detection" in x]
    old = [x["detection"] for x in ref["records"] if "detection" in x]
    assert det and all(d["status"] == "ok" for d in det)
    assert [d["thresholds"] for d in det] != [d["thresholds"] for d in old]
    # other contacts: the stored predictors predict the new injected clips; still no refit
    logs.clear()
    r, logs, res = _rerun(out, "detection.contacts.levels=[0.2, 0.5]", logs=logs)
    assert r.n_cached == len(res["records"])
    again = [m for m in logs if "from its stored predictor" in m]
    assert len(again) == len([x for x in res["records"] if "detection" in x]) > 0
    assert all(x["detection"]["status"] == "ok" for x in res["records"] if "detection" in x)


def test_tampered_or_missing_predictions_are_recomputed(finished, tmp_path, logs) -> None:
    out = _copy(finished, tmp_path)
    ref = json.loads((out / "results.json").read_text())
    recs = ref["records"]
    tables_before = {p.name: p.read_text() for p in (out / "tables").glob("*.csv")}
    # edit one prediction of the ARX unit (its file keeps its name) and delete the persistence unit's model
    arx = next(x for x in recs if x["predictor"] == "arx_inc")
    path = artifacts.blob_dir(out) / f"{arx['artifacts']['pred']}.npy"
    pred = np.load(path)
    pred[0, 0] += 1.0
    np.save(path, pred)
    pers = next(x for x in recs if x["predictor"] == "persistence" and x["task"] == "forecast")
    (artifacts.blob_dir(out) / f"{pers['artifacts']['model']}.model").unlink()
    r, logs, res = _rerun(out, logs=logs)
    assert r.n_cached == len(recs) - 2  # those two units refit, the others read back
    bad = [m for m in logs if "discarding" in m]
    assert len(bad) == 2 and any(arx["artifacts"]["pred"] in m and "hash" in m for m in bad)
    assert any("missing" in m for m in bad)
    assert {p.name: p.read_text() for p in (out / "tables").glob("*.csv")} == tables_before
    assert [x["metrics"] for x in res["records"]] == [x["metrics"] for x in recs]
