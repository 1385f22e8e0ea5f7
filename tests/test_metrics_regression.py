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
    records = regression.run_quick(out, log=lambda *a: None)
    return out, records


def test_metrics_match_references(quick_run):
    _, records = quick_run
    ref = json.loads(regression.REFERENCE.read_text())["metrics"]
    failures = regression.compare(ref, regression.summarise(records))
    assert not failures, "metrics moved past their tolerance:\n" + "\n".join(failures)


def test_every_predictor_scored_on_the_same_samples_and_persistence_present(quick_run):
    _, records = quick_run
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
    forecast_groups = {(r["split"], r["noise_scale"]) for r in records if r["task"] == "forecast"}
    with_persistence = {(r["split"], r["noise_scale"]) for r in records if r["predictor"] == "persistence"}
    assert forecast_groups == with_persistence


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


def test_resume_reuses_finished_units(quick_run):
    """A second run over the same folder computes nothing new: every unit comes from its cached file."""
    from benchmark import config
    from benchmark.experiment import Runner, enumerate_units

    out, records = quick_run
    cfg = config.load("quick")
    runner = Runner(cfg, out, resume=True, log=lambda *a: None)
    from benchmark import workload

    workload.prepare_dataset(runner)
    units = enumerate_units(cfg)
    paths = [runner.unit_path(u, workload.data_for(runner, u).data_id) for u in units]
    assert all(p.exists() for p in paths)
    assert len(units) == len(records)
