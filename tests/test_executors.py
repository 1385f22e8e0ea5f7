"""Executors: the same numbers under serial, local and ray; a killed worker's unit retried once, then failed."""

from __future__ import annotations

import os
import signal

import pytest

from benchmark import executors
from benchmark.experiment import Runner, enumerate_units
from tests.test_run_integrity import silent, tiny_cfg


def _metrics(records: list[dict]) -> list:
    return [(r["predictor"], r["task"], r["metrics"]["all"]["mae"]) for r in records]


@pytest.fixture(scope="module")
def serial_records(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    r = Runner(tiny_cfg(), out, log=silent, executor="serial")
    r.run()
    import json

    return json.loads((out / "results.json").read_text())["records"]


def test_local_executor_gives_bit_identical_metrics(serial_records, tmp_path) -> None:
    import json

    r = Runner(tiny_cfg(), tmp_path, log=silent, executor="local", workers=2)
    r.run()
    local = json.loads((tmp_path / "results.json").read_text())["records"]
    assert _metrics(local) == _metrics(serial_records)


def test_ray_executor_gives_bit_identical_metrics(serial_records, tmp_path) -> None:
    if not executors.ray_available():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CI=true but ray is not installed (make setup installs the [ray] extra)")
        pytest.skip("ray is not installed (optional extra: pip install -e '.[ray]')")
    import json

    r = Runner(tiny_cfg(), tmp_path, log=silent, executor="ray", workers=2)
    r.run()
    ray_recs = json.loads((tmp_path / "results.json").read_text())["records"]
    assert _metrics(ray_recs) == _metrics(serial_records)


def _ctx_and_units():
    cfg = tiny_cfg('predictors={"forecast": ["persistence", "arx_inc"], "forecast_planned": ["persistence"], '
                   '"inverse_dynamics": ["arx"]}')
    r = Runner(cfg, "/nonexistent", log=silent)
    r._load_dataset()
    return r.context(), enumerate_units(cfg)


def test_killed_worker_is_retried_once_then_failed(tmp_path, monkeypatch) -> None:
    ctx, units = _ctx_and_units()
    real = executors.compute
    flag = tmp_path / "killed_once"

    def flaky(c, unit):
        if unit.predictor == "persistence" and not flag.exists():
            flag.write_text("x")
            os.kill(os.getpid(), signal.SIGKILL)
        if unit.predictor == "arx_inc":
            os.kill(os.getpid(), signal.SIGKILL)
        return real(c, unit)

    monkeypatch.setattr(executors, "compute", flaky)
    logs: list[str] = []
    out = dict(executors.run_local(ctx, units, list(range(len(units))), workers=1, log=logs.append))
    by = {units[i].predictor: rec for i, rec in out.items()}
    assert by["persistence"]["status"] == "ok" and "pred" in by["persistence"]["_outputs"]  # scored by the driver
    assert by["arx_inc"]["status"] == "failed" and "died twice" in by["arx_inc"]["failure"]
    assert sum("retrying" in m for m in logs) >= 2
