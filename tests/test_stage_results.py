"""Stages exchange typed results: each stage returns what it computed (never writes into a shared dict), and
:class:`benchmark.stages.results.RunResults` is the one place that lays out ``results.json``."""

from __future__ import annotations

import inspect
from dataclasses import fields

from benchmark.stages import detection, identification, summary, tabulate
from benchmark.stages.results import ExcitationResults, RunResults, TableResults

STAGES = [identification.excitation_stage, identification.identification_stage, tabulate.tables_stage,
          tabulate.traces_stage, tabulate.noise_floors, detection.detection_stage, summary.write_summary]


def _tables(**kw) -> TableResults:
    base = {f.name: f"<{f.name}>" for f in fields(TableResults)}
    return TableResults(**{**base, **kw})


def test_no_stage_takes_the_runner_or_the_whole_results() -> None:
    for fn in STAGES:
        params = list(inspect.signature(fn).parameters)
        assert params[0] == "ctx", fn.__name__
        assert not {"runner", "results", "run", "log"} & set(params), (fn.__name__, params)


def test_stages_declare_what_they_return() -> None:
    hints = {fn.__name__: inspect.signature(fn).return_annotation for fn in STAGES}
    assert hints["excitation_stage"] == "ExcitationResults" and hints["tables_stage"] == "TableResults"
    assert all(h is not inspect.Signature.empty and h != "None" for h in hints.values()), hints


def test_results_json_keys_in_stage_order_absent_sections_left_out() -> None:
    r = RunResults(dataset={"name": "toy"}, records=[{"a": 1}], noise_floor={}, tables=_tables(),
                   traces=[], summary=["text"], run={"wall_s": 1.0})
    out = r.to_json()
    assert list(out) == ["dataset", "records", "noise_floor", *[f.name for f in fields(TableResults)], "traces",
                         "summary", "run"]
    assert out["compare"] == "<compare>" and "excitation" not in out and "detection" not in out
    full = RunResults(dataset={}, dataset_summary={"n": 1}, excitation={"cond": 2.0}, identification={"rows": []},
                      tables=_tables(), detection={"tables": []}, run={})
    keys = list(full.to_json())
    assert keys[:4] == ["dataset", "dataset_summary", "excitation", "identification"]
    assert keys.index("comparisons") < keys.index("detection") < keys.index("traces")


def test_the_excitation_result_carries_the_design_apart_from_its_entry() -> None:
    ex = ExcitationResults(entry={"cond": 3.0}, design=object())
    r = RunResults(dataset={}, excitation=ex.entry)
    assert r.to_json()["excitation"] == {"cond": 3.0}  # the design object never reaches results.json
