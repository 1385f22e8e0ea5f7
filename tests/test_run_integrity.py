"""Results that cannot lie: configuration checked before work, checked cache records, one run per folder, resume
after kill -9 with tables identical to an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from benchmark import cache as cache_mod
from benchmark import config
from benchmark.experiment import Runner, cli_main, enumerate_units

REPO = Path(__file__).resolve().parents[1]
TINY = ['splits=["low_speed_multi_load"]', 'tasks=["forecast"]', "seeds=[0]",
        'predictors={"forecast": ["persistence", "arx_inc", "cnn_tcn_inc"], "forecast_planned": ["persistence"],'
        ' "inverse_dynamics": ["arx"]}',
        "window_sweep.enabled=false", "size_sweep.enabled=false",
        "noise_sweep.enabled=false", "excitation.enabled=false",
        "identification.enabled=false", "paper_preprocessing.enabled=false", "detection.enabled=false",
        "executor=serial",
        "training.max_epochs=2", "traces.predictors=[]"]


def tiny_cfg(*extra: str) -> dict:
    return config.load("quick", overrides=TINY + list(extra))


def silent(*_a) -> None:
    pass


@pytest.mark.parametrize("override,needle", [
    ("training.max_epochs=\"3\"", "training.max_epochs"),
    ("training.lr=fast", "training.lr"),
    ("training.batch_size=0", "training.batch_size"),
    ("training.max_epochs=0", "training.max_epochs"),
    ("window=40", "window"),
    ('predictors.forecast=["persistence", "cnn-tcn"]', "predictors.forecast"),
    ('splits=["low_speed"]', "splits"),
    ("training.lr=[1,", "not valid JSON"),
    ('window_sweep.split="multi_speed_low_load"', "window_sweep.split"),
    ('predictor_options={"cnn_tcn": {"chanels": 8}}', "predictor_options.cnn_tcn"),
    ('predictor_options={"cnn-tcn": {}}', "predictor_options.cnn-tcn"),
    ('tasks="forecast"', "tasks"),
    ("twin.overrides.rate_hertz=12", "twin.overrides"),
    ("twin.overrides.rate_hz=\"fast\"", "twin.overrides.rate_hz"),
    ('predictors.forecast=["arx"]', "persistence"),
    ("executor=cluster", "executor"),
    ("training.device=tpu", "training.device"),
    ("training.train_mode=slices", "training.train_mode"),
])
def test_config_errors_name_the_key(override: str, needle: str) -> None:
    extra = ['splits=["low_speed_multi_load"]'] if override.startswith("window_sweep") else []
    t0 = time.perf_counter()
    with pytest.raises(config.ConfigError, match=needle.replace("[", r"\[").replace(".", r"\.")) as err:
        config.load("quick", overrides=extra + [override])
    assert time.perf_counter() - t0 < 20.0  # refused before any stage (a stage takes minutes); not a speed test
    assert "expected" in str(err.value) or "valid" in str(err.value) or "JSON" in str(err.value) \
        or "must hold" in str(err.value)


def test_twin_overrides_checked_under_every_profile() -> None:
    for profile in ("quick", "paper"):
        cfg = config.load(profile, overrides=["twin.overrides.rate_hz=12"])
        assert cfg["twin"]["overrides"]["rate_hz"] == 12


def test_cli_exit_2_on_config_errors(tmp_path, capsys) -> None:
    assert cli_main(["--profile", "quick", "--config", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli_main(["--profile", "quick", "--set", "training.max_epochs=0"]) == 2


def test_checked_records_refuse_truncated_foreign_and_edited(tmp_path, logs) -> None:
    key = {"unit": 1}
    p = tmp_path / "u.json"
    cache_mod.save_checked(p, key, {"metrics": {"sum": 1.5}})
    assert cache_mod.load_checked(p, key) == {"metrics": {"sum": 1.5}}
    assert cache_mod.load_checked(p, {"unit": 2}) is None and "another unit" in logs[-1]
    assert not p.exists()  # discarded
    cache_mod.save_checked(p, key, {"metrics": {"sum": 1.5}})
    p.write_text(p.read_text().replace("1.5", "0.5"))
    assert cache_mod.load_checked(p, key) is None and "checksum" in logs[-1]
    for text in ("{}", "", p.read_text()[:20] if p.exists() else '{"format": "x"'):
        p.write_text(text)
        assert cache_mod.load_checked(p, key) is None and str(p) in logs[-1]


def test_code_version_follows_the_source(tmp_path, monkeypatch) -> None:
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(cache_mod, "REPO_ROOT", tmp_path)
    cache_mod.code_version.cache_clear()
    v1 = cache_mod.code_version(("pkg",))
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    cache_mod.code_version.cache_clear()
    assert cache_mod.code_version(("pkg",)) != v1
    cache_mod.code_version.cache_clear()


def test_unit_key_holds_the_longest_window_and_cutoff() -> None:
    cfg = tiny_cfg()
    r = Runner(cfg, Path("/nonexistent"))
    r.data_ids = {1.0: "d"}
    u = enumerate_units(cfg)[0]
    k1 = r.unit_path(u)
    r2 = Runner(tiny_cfg("window_sweep.enabled=true", "window_sweep.windows=[8, 20]"), Path("/nonexistent"))
    r2.data_ids = {1.0: "d"}
    assert r2.unit_path(u) != k1  # another longest window: other test samples, another record
    r3 = Runner(tiny_cfg("preprocess.cutoff_hz=3.0"), Path("/nonexistent"))
    r3.data_ids = {1.0: "d"}
    assert r3.unit_path(u) != k1


def test_second_run_into_a_locked_folder_is_refused(tmp_path, capsys) -> None:
    with cache_mod.RunLock(tmp_path):
        with pytest.raises(cache_mod.RunLocked, match="in use by another run") as err:
            cache_mod.RunLock(tmp_path).acquire()
        assert str(tmp_path) in str(err.value) and f"pid {os.getpid()}" in str(err.value)  # folder and owner
        assert cli_main(["--profile", "quick", "--out", str(tmp_path)] + sum((["--set", s] for s in TINY), [])) == 3
    assert "in use" in capsys.readouterr().err
    with cache_mod.RunLock(tmp_path):  # released: free again
        pass


def test_lock_of_a_dead_run_is_no_obstacle(tmp_path) -> None:
    """An OS lock goes with its process: a run killed with -9 while holding it leaves nothing in the way."""
    code = ("import os, sys; from benchmark.cache import RunLock; l = RunLock(sys.argv[1]); l.acquire(); "
            "print('held', flush=True); os.kill(os.getpid(), 9)")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=REPO, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=60)
    assert proc.returncode == -signal.SIGKILL and "held" in proc.stdout
    assert (tmp_path / ".run.owner").exists()  # its owner note is left behind, and harmless
    with cache_mod.RunLock(tmp_path) as lock:
        assert lock.held and json.loads((tmp_path / ".run.owner").read_text())["pid"] == os.getpid()


def _tables(out: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((out / "tables").glob("*.csv"))}


@pytest.mark.slow
def test_kill_9_resume_and_corrupt_records_give_identical_tables(tiny_run, tmp_path, logs) -> None:
    """An uninterrupted run of :data:`TINY` (the session's ``tiny_run``) against one killed with -9 after its second
    unit, then resumed with one of its records corrupted: the same tables, byte for byte."""
    expected = _tables(tiny_run)
    assert expected  # the tables compared below, each labelled with its data kind (a twin run: SIMULATED)
    for name in expected:
        assert "SIMULATED data" in (tiny_run / "tables" / name).with_suffix(".md").read_text(), name
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "benchmark", "run", "--profile", "quick", "--out", str(out)]
    for s in TINY:
        args += ["--set", s]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and len(list((out / "units").glob("*.json"))) < 2:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = list((out / "units").glob("*.json"))
    assert 2 <= len(done) < 3, "the run was to be killed after its second unit"
    assert not list((out / "units").glob("*.tmp"))  # nothing half written
    # a stale lock of the killed run is taken over; a corrupted record is recomputed
    done[0].write_text("{}")
    r = Runner(tiny_cfg(), out)
    r.run()
    assert r.n_cached == 1 and any("discarding" in m and done[0].name in m for m in logs)
    assert _tables(out) == expected


def test_identification_runs_without_the_excitation_stage(tmp_path) -> None:
    """With excitation disabled the twin identifies on a random feasible Fourier trajectory (once a crash)."""
    out = tmp_path / "o"
    Runner(tiny_cfg("identification.enabled=true",
                    'predictors={"forecast": ["persistence"], "forecast_planned": ["persistence"], '
                    '"inverse_dynamics": ["arx"]}'), out).run()
    models = json.loads((out / "identification.json").read_text())["models"]
    lmi = [m for m in models.values() if m.get("method") == "lmi"]
    assert lmi and all(min(m["masses_kg"]) > 0 for m in lmi)
