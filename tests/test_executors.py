"""Executors: the same bytes under serial, local and ray (tables, aggregate, records without timings); a killed
worker's unit retried once, then failed; more workers than units are capped."""

from __future__ import annotations

import os
import signal

import pytest

from benchmark import executors
from benchmark.experiment import Runner, enumerate_units
from tests.test_env_independence import fingerprint
from tests.test_run_integrity import tiny_cfg


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    """The serial run in this process, after whatever other tests set here: a unit's fit sets every thread count
    itself (issue 26: torch's MKL kept two threads that ``torch.get_num_threads()`` did not show, and this baseline
    had to run in a fresh process; :func:`learners.threads._set_torch`)."""
    out = tmp_path_factory.mktemp("serial")
    Runner(tiny_cfg(), out, executor="serial").run()
    return fingerprint(out)


def test_local_executor_gives_identical_bytes(serial_run, tmp_path, logs) -> None:
    Runner(tiny_cfg(), tmp_path, executor="local", workers=8).run()
    assert fingerprint(tmp_path) == serial_run
    assert any("--workers 8: capped at 3 (the units to compute)" in m for m in logs)


def test_ray_executor_gives_identical_bytes(serial_run, tmp_path) -> None:
    if not executors.ray_available():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CI=true but ray is not installed (make setup installs the [ray] extra)")
        pytest.skip("ray is not installed (optional extra: pip install -e '.[ray]')")
    Runner(tiny_cfg(), tmp_path, executor="ray", workers=2).run()
    assert fingerprint(tmp_path) == serial_run


def test_every_executor_is_a_run_function_of_one_signature() -> None:
    import inspect

    assert list(executors.EXECUTORS) == ["serial", "local", "ray"]
    sigs = {name: list(inspect.signature(run).parameters) for name, run in executors.EXECUTORS.items()}
    assert all(s == ["ctx", "units", "todo", "opts"] for s in sigs.values()), sigs


def test_a_replaced_compute_reaches_the_executor_and_one_local_unit_runs_here(monkeypatch) -> None:
    """Tests replace ``executors.compute`` (to forbid a refit); the registry looks it up when a run starts. The
    ``local`` executor runs a single unit in this process (no pool), telling ``on_start`` as serial does."""
    seen: list = []
    monkeypatch.setattr(executors, "compute", lambda c, unit: {"unit": unit, "pid": os.getpid()})
    for name in ("serial", "local"):
        out = list(executors.EXECUTORS[name]("ctx", ["a", "b"], [1], executors.Options(on_start=seen.append)))
        assert out == [(1, {"unit": "b", "pid": os.getpid()})]
    assert seen == [1, 1]


def _ctx_and_units():
    cfg = tiny_cfg('predictors={"forecast": ["persistence", "arx_inc"], "forecast_planned": ["persistence"], '
                   '"inverse_dynamics": ["arx"]}')
    r = Runner(cfg, "/nonexistent")
    r._load_dataset()
    return r.context(), enumerate_units(cfg)


def test_killed_worker_is_retried_once_then_failed(tmp_path, monkeypatch, logs) -> None:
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
    out = dict(executors.run_local(ctx, units, list(range(len(units))), executors.Options(workers=1)))
    by = {units[i].predictor: rec for i, rec in out.items()}
    assert by["persistence"]["status"] == "ok" and "pred" in by["persistence"]["_outputs"]  # scored by the driver
    assert by["arx_inc"]["status"] == "failed" and "died twice" in by["arx_inc"]["failure"]
    assert sum("retrying" in m for m in logs) >= 2


@pytest.mark.slow
def test_ray_worker_killed_is_resubmitted_once_then_failed(tmp_path) -> None:
    """Under Ray the driver, not Ray (whose retry races with a cancel and aborts the driver), resubmits a unit whose
    worker died, once: a unit killed once finishes, one killed every time is failed; an exception raised in a task
    fails its unit without a retry."""
    from dataclasses import replace

    if not executors.ray_available():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CI=true but ray is not installed (make setup installs the [ray] extra)")
        pytest.skip("ray is not installed (optional extra: pip install -e '.[ray]')")
    ctx, units = _ctx_and_units()
    persistence = next(u for u in units if u.predictor == "persistence")
    units = [persistence, next(u for u in units if u.predictor == "arx_inc"), replace(persistence, seed=7)]
    killed, raised = tmp_path / "killed_once", tmp_path / "raised"
    real = executors.compute

    def flaky(c, unit):  # pickled by value into the Ray workers
        if unit.predictor == "persistence" and unit.seed == 0 and not killed.exists():
            killed.write_text("x")
            os.kill(os.getpid(), signal.SIGKILL)
        if unit.predictor == "arx_inc":
            os.kill(os.getpid(), signal.SIGKILL)
        if unit.seed == 7:
            with open(raised, "a") as fh:
                fh.write("x")
            raise RuntimeError("a bug outside the unit's own error handling")
        return real(c, unit)

    out = dict(executors.run_ray(ctx, units, list(range(len(units))), executors.Options(workers=2, task=flaky)))
    assert sorted(out) == [0, 1, 2]
    assert killed.exists() and out[0]["status"] == "ok" and "pred" in out[0]["_outputs"]
    assert out[1]["status"] == "failed" and "failed after its retry: WorkerCrashedError" in out[1]["failure"]
    assert out[2]["status"] == "failed" and "RayTaskError" in out[2]["failure"]
    assert raised.read_text() == "x"  # run once: an exception in a task is not retried
