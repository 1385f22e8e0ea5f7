"""Signals end a run cleanly under every executor: workers stopped, finished units kept (and found by a rerun), the
lock released, one line saying how to resume, exit 128 + signal; a repeated Ctrl-C never hangs; Ray dumps no stacks.

Each subprocess test runs ``python -m benchmark run`` on a tiny config whose networks train far longer than the
test waits, signals it once the first unit file is written, and checks what is left."""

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
from benchmark import config, executors
from benchmark.experiment import Runner, enumerate_units
from tests.conftest import require

REPO = Path(__file__).resolve().parents[1]
#: persistence units finish in a second; the network units would train for minutes
LONG = ['splits=["low_speed_multi_load"]', 'tasks=["forecast"]', "seeds=[0,1,2]",
        'predictors={"forecast": ["persistence", "cnn_tcn_inc"], "forecast_planned": ["persistence"], '
        '"inverse_dynamics": ["arx"]}',
        "window_sweep.enabled=false", "size_sweep.enabled=false",
        "noise_sweep.enabled=false", "excitation.enabled=false",
        "identification.enabled=false", "paper_preprocessing.enabled=false", "detection.enabled=false",
        "training.max_epochs=500", "training.patience=500", "traces.predictors=[]"]


def _session(sid: int) -> list[int]:
    """Live processes of session ``sid`` (the driver started with ``start_new_session``: its workers, and any
    orphan reparented to PID 1, keep the session id)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(d))
    return out


def _start(tmp_path: Path, executor: str) -> tuple[subprocess.Popen, Path, Path]:
    out = tmp_path / "out"
    log = tmp_path / "log.txt"
    args = [sys.executable, "-m", "benchmark", "run", "--profile", "quick", "--out", str(out), "--executor", executor]
    for s in LONG:
        args += ["--set", s]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with open(log, "w") as fh:
        proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not list((out / "units").glob("*.json")):
        time.sleep(0.1)
    assert proc.poll() is None, f"the run ended before it was signalled:\n{log.read_text()[-3000:]}"
    return proc, out, log


def _stopped(proc: subprocess.Popen, log: Path, limit_s: float) -> tuple[int, float, list[int]]:
    """Exit status, seconds to exit, processes of the run's session still alive after the driver exited."""
    t0 = time.time()
    try:
        rc = proc.wait(limit_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"the run did not exit within {limit_s} s of the signal:\n{log.read_text()[-3000:]}")
    took = time.time() - t0
    left = _session(proc.pid)
    deadline = time.time() + 2.0
    while left and time.time() < deadline:
        time.sleep(0.1)
        left = _session(proc.pid)
    for pid in left:  # leave nothing behind for the next test, then fail
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return rc, took, left


def _check_kept(out: Path, log: Path, resume: bool = False) -> None:
    """The resume line was printed, every unit file left is a whole checked record, and the lock is free; with
    ``resume``, a rerun of the same config finds every kept unit under its own key (what the resume reads)."""
    text = log.read_text()
    assert "to resume, rerun: python -m benchmark run" in text and "Traceback" not in text, text[-3000:]
    files = sorted((out / "units").glob("*.json"))
    assert files and not list((out / "units").glob("*.tmp"))
    for f in files:
        blob = json.loads(f.read_text())
        assert blob["format"] == cache_mod.FORMAT and blob["checksum"] == cache_mod.checksum(blob["record"])
    with cache_mod.RunLock(out):  # free: the OS lock went with the run
        pass
    if resume:
        cfg = config.load("quick", overrides=LONG)
        r = Runner(cfg, out)
        r._load_dataset()
        found = [u for u in enumerate_units(cfg)
                 if cache_mod.load_checked(r.unit_path(u), r.unit_ident(u)) is not None]
        assert len(found) == len(files)


def test_ctrl_c_stops_the_pool_and_a_second_ctrl_c_does_not_hang(tmp_path) -> None:
    proc, out, log = _start(tmp_path, "local")
    assert len(_session(proc.pid)) >= 2  # the driver and its pool workers, busy training
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground group
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    rc, took, left = _stopped(proc, log, 30)
    assert rc == 130 and not left, (rc, left, log.read_text()[-2000:])
    assert "stopped 2 worker(s)" in log.read_text() or "stopped 1 worker(s)" in log.read_text()
    _check_kept(out, log, resume=True)


def test_sigterm_to_the_driver_leaves_no_orphan_workers(tmp_path) -> None:
    proc, out, log = _start(tmp_path, "local")
    os.kill(proc.pid, signal.SIGTERM)  # kill, systemd, a container stop: the driver alone
    rc, took, left = _stopped(proc, log, 30)
    assert rc == 143 and not left, (rc, left, log.read_text()[-2000:])
    _check_kept(out, log)


def test_sighup_to_the_whole_group_stops_the_run_as_ctrl_c_does(tmp_path) -> None:
    """A closed terminal (or an ssh session that drops): SIGHUP to the run's whole process group, the driver and its
    pool workers at once. The run ends 129 with the resume line, nothing left running, the finished units kept."""
    proc, out, log = _start(tmp_path, "local")
    os.killpg(proc.pid, signal.SIGHUP)
    rc, took, left = _stopped(proc, log, 30)
    assert rc == 128 + signal.SIGHUP and not left, (rc, left, log.read_text()[-2000:])
    assert "interrupted (SIGHUP)" in log.read_text()
    _check_kept(out, log, resume=True)


@pytest.mark.slow
def test_sigterm_under_ray_exits_143_without_a_stack_dump(tmp_path) -> None:
    require(executors.ray_available(), "ray is not installed (the [ray] extra: pip install -e '.[ray]')")
    proc, out, log = _start(tmp_path, "ray")
    os.kill(proc.pid, signal.SIGTERM)
    rc, took, left = _stopped(proc, log, 60)
    text = log.read_text()
    assert rc == 143 and not left, (rc, left, text[-2000:])
    assert "SIGABRT" not in text and "*** " not in text and "stack trace" not in text.lower()
    _check_kept(out, log)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_each_signal_raises_run_interrupted_once_with_its_exit_code(sig, capsys) -> None:
    before = {s: signal.getsignal(s) for s in executors.STOP_SIGNALS}
    with executors.stop_on_signals():
        with pytest.raises(executors.RunInterrupted) as err:
            os.kill(os.getpid(), sig)
            time.sleep(5)  # the handler raises at once; never reached
        assert err.value.signum == sig and err.value.exit_code == 128 + sig
        assert isinstance(err.value, KeyboardInterrupt)  # every Ctrl-C path handles SIGTERM and SIGHUP alike
        os.kill(os.getpid(), sig)  # a repeat while the run stops is noted, not raised
        time.sleep(0.05)
    assert "already stopping" in capsys.readouterr().err
    assert {s: signal.getsignal(s) for s in executors.STOP_SIGNALS} == before


def test_handlers_restored_and_a_library_reraise_keeps_the_signal() -> None:
    before = {s: signal.getsignal(s) for s in executors.STOP_SIGNALS}
    with pytest.raises(executors.RunInterrupted) as err:
        with executors.stop_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)
            except KeyboardInterrupt:
                raise KeyboardInterrupt() from None  # what Ray's wait does with the handler's exception
    assert err.value.signum == signal.SIGTERM
    assert {s: signal.getsignal(s) for s in executors.STOP_SIGNALS} == before


def _pool_stop_check() -> tuple[int, float, bool, bool]:
    pool = executors._Pool(2, 1)
    futs = [pool.executor.submit(time.sleep, 60) for _ in range(4)]
    deadline = time.time() + 20
    while len(pool.workers()) < 2 and time.time() < deadline:
        time.sleep(0.05)
    procs = pool.workers()
    took = pool.stop()
    return (len(procs), took, any(p.is_alive() for p in procs), all(f.cancelled() or f.done() for f in futs[2:]))


def test_pool_stop_ends_busy_workers_within_seconds() -> None:
    """The pool's workers, found through multiprocessing's public API, are terminated (then killed) at once.
    Checked in a fresh process, as a run's driver is one: the test process carries what earlier tests installed
    (Ray's among them), and in the full suite it saw the workers still alive after ``stop``; that state was not
    pinned down, and a run's driver never has it beside a local pool."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
        n, took, alive, cancelled = ex.submit(_pool_stop_check).result(timeout=120)
    assert n == 2
    assert took < executors.STOP_GRACE_S + 2 and not alive
    assert cancelled
