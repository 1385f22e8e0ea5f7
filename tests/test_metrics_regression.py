"""Regression tests on the metrics: the quick profile end to end, held to the stored references.

One run of the quick profile (a small SIMULATED twin, every predictor, two seeds; ~1.5-3 min on 2 cores) feeds all
tests in this module. After an intended change: ``python -m benchmark bless`` (see benchmark/regression.py).
"""

from __future__ import annotations

import json

import pytest

from benchmark import regression


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    records = regression.run_quick(out)
    return out, records


def test_metrics_match_references(quick_run):
    _, records = quick_run
    ref = json.loads(regression.REFERENCE.read_text())["metrics"]
    failures = regression.compare(ref, regression.summarise(records))
    assert not failures, "metrics moved past their tolerance:\n" + "\n".join(failures)


def test_detection_matches_references(quick_run):
    _, records = quick_run
    ref = json.loads(regression.REFERENCE.read_text())
    det = regression.deterministic_rows(ref["metrics"])
    failures = regression.compare_detection(ref["detection"], regression.summarise_detection(records), det)
    assert not failures, "detection numbers moved:\n" + "\n".join(failures)
    assert ref["detection"], "the quick profile scores its main units as contact detectors"


def test_every_predictor_scored_on_the_same_samples_and_persistence_present(quick_run):
    _, records = quick_run
    assert all(r.get("status") != "failed" for r in records), [r.get("failure") for r in records]
    by_group: dict[tuple, set] = {}
    for r in records:
        key = (r["split"], r["task"], r["window"], r["noise_scale"])
        by_group.setdefault(key, set()).add(r["metrics"]["all"]["n_samples"])
    assert all(len(v) == 1 for v in by_group.values()), by_group
    # and across window lengths too (targets aligned on the longest window)
    by_split: dict[tuple, set] = {}
    for r in records:
        by_split.setdefault((r["split"], r["task"], r["noise_scale"]), set()).add(r["metrics"]["all"]["n_samples"])
    assert all(len(v) == 1 for v in by_split.values()), by_split
    for task in ("forecast", "forecast_planned"):
        groups = {(r["split"], r["noise_scale"]) for r in records if r["task"] == task}
        with_persistence = {(r["split"], r["noise_scale"]) for r in records
                            if r["predictor"] == "persistence" and r["task"] == task}
        assert groups == with_persistence


def test_report_and_tables_written_and_labelled_simulated(quick_run):
    out, _ = quick_run
    assert (out / "benchmark.pdf").stat().st_size > 10_000
    assert (out / "benchmark.pdf").read_bytes()[:5] == b"%PDF-"
    res = json.loads((out / "results.json").read_text())
    assert res["run"]["simulated"] is True
    assert {t["split"] for t in res["tables"]} == {"low_speed_multi_load", "multi_speed_low_load",
                                                   "multi_speed_high_load"}
    for tab in res["tables"]:
        md = (out / tab["csv"]).with_suffix(".md").read_text()
        assert "SIMULATED" in md and "predictor" in md
        if tab["task"] == "forecast":
            assert "persistence" in md and "REAL CURA6" in md
        assert (out / tab["csv"]).with_suffix(".tex").exists()


def test_resume_reuses_finished_units(quick_run, logs):
    """A second run over the same folder computes no unit: its unit step (``Runner.run_units``, what ``run`` calls)
    reads every unit, the size sweep's among them, back from its checked record, which names the outputs the first
    run stored. (The stages after the units are not rerun here; tests/test_run_integrity.py resumes a whole run.)"""
    from benchmark import config
    from benchmark.experiment import Runner, enumerate_units

    out, records = quick_run
    cfg = config.load("quick")
    runner = Runner(cfg, out, resume=True)
    runner._load_dataset()
    units = enumerate_units(cfg, runner.dataset, runner.splits[runner.dataset.base_variant(cfg)])
    assert any(u.train_clips for u in units)  # the size sweep's units are among them
    assert len(units) == len(records)
    again = runner.run_units(units)
    assert runner.n_cached == len(units) and runner.n_failed == 0
    assert f"{len(units)} units: {len(units)} from the cache, 0 to compute" in " ".join(logs)

    def stored(recs):  # each unit's stored outputs (fitted model, predictions, targets: their SHA-256)
        return sorted((regression.row_key(r), r["seed"], sorted(r.get("artifacts", {}).items())) for r in recs)

    assert stored(again) == stored(records)


def test_learned_rows_learn_something(quick_run):
    """Quick-profile networks are trained enough to mean something (twin, main units, mean over seeds of the sum of
    the joints' MAE), each against a reference row of the same split and task:

    * every forecast network (the hybrid among them) within 2x persistence (the references: 0.85-1.40x);
    * every inverse-dynamics network within 1.2x the linear (ARX) baseline (the references: 0.88-1.15x: a network
      does not always beat ARX on one seed pair, so this is no "at least matches");
    * the inverse-dynamics hybrid (physics + network, shrunk towards the physics on validation) within 1.1x the LMI
      model it starts from (the references: 0.94-1.00x).

    (Plain inverse-dynamics networks are held to ARX, not to the LMI model: on the quick profile's five short clips
    their validation loss rises from the first epochs, see README.)"""
    _, records = quick_run
    s = regression.summarise([r for r in records if r["group"] == "main"])
    nets = ("mc_lstm", "cnn_lstm", "tcn", "cnn_tcn", "cnn_tcn_opt", "hybrid")
    for key, row in s.items():
        split, task, pred = key.split("|")[:3]
        if pred.removesuffix("_inc") not in nets:
            continue
        assert row["status"] != "failed", key
        if task.startswith("forecast"):
            floor = s[key.replace(f"|{pred}|", "|persistence|")]["sum_mae"]
            assert row["sum_mae"] <= 2.0 * floor, (key, row["sum_mae"], floor)
        elif pred == "hybrid":
            floor = s[key.replace(f"|{pred}|", "|rigid_body_lmi|")]["sum_mae"]
            assert row["sum_mae"] <= 1.1 * floor, (key, row["sum_mae"], floor)
        else:
            floor = s[key.replace(f"|{pred}|", "|arx|")]["sum_mae"]
            assert row["sum_mae"] <= 1.2 * floor, (key, row["sum_mae"], floor)


def test_broken_training_fails_the_regression_comparison(quick_run):
    """Shuffled training targets (a broken pipeline that still runs) must move the metrics past the tolerance."""
    import numpy as np

    from benchmark import config
    from benchmark.data.windows import WindowSet
    from benchmark.experiment import Runner, enumerate_units
    from benchmark.stages.units import run_unit
    from benchmark.stages.windows import UnitData, data_for

    out, records = quick_run
    cfg = config.load("quick")
    runner = Runner(cfg, out, resume=True)
    runner._load_dataset()
    unit = next(u for u in enumerate_units(cfg) if u.predictor == "cnn_tcn_inc" and u.group == "main")
    d = data_for(runner, unit)
    perm = np.random.default_rng(0).permutation(len(d.train))
    tr = d.train
    broken = WindowSet(x=tr.x, y=tr.y[perm], k_next=tr.k_next, task=tr.task, tau_last=tr.tau_last,
                       clip_id=tr.clip_id, moving=tr.moving)
    rec = run_unit(runner, unit, UnitData(train=broken, val=d.val, test=d.test, data_id=d.data_id))
    key = regression.row_key(rec)
    mutated = [r for r in records if regression.row_key(r) != key] + [rec]
    ref = json.loads(regression.REFERENCE.read_text())["metrics"]
    failures = regression.compare(ref, regression.summarise(mutated))
    assert any(f.startswith(key) for f in failures), failures
