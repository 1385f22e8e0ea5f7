"""Executors: how the units of a run are computed. Workers only compute; the driver alone writes unit files.

* ``serial``: one after another in this process.
* ``local`` (default): a fork-based process pool, one worker per CPU (never more workers than units). A worker that
  dies mid-unit (killed, out of memory) breaks the pool: the pool is rebuilt and the units in flight are retried
  once, then marked failed.
* ``ray``: units as Ray tasks (one CPU each, a GPU where training uses one) on an existing cluster (``ray_address``,
  e.g. ``"auto"``) or on a local Ray instance started for the run. The data a unit needs (the splits) is put into the
  object store once; a task whose worker dies is resubmitted once by the driver, then marked failed.

**Signals** (:func:`stop_on_signals`, around the whole run): SIGINT (Ctrl-C), SIGTERM (``kill``, systemd, SLURM, a
container stop) and SIGHUP (the terminal closed) raise :class:`RunInterrupted` in the driver under every executor.
The executor then stops its workers: the local pool's processes (``multiprocessing.active_children``, the public
API) are terminated and, after a grace of :data:`STOP_GRACE_S`, killed; a Ray instance started for the run is
shut down (its workers with it), tasks on an existing cluster are cancelled. Finished units are already on disk
(the driver writes each as it arrives), the run lock is released, and the command exits ``128 + signal`` (130, 143,
129) with one line saying how to resume. A repeated signal while stopping is ignored (stopping takes at most a
few seconds), so it never hangs.
Pool workers ignore SIGINT and SIGHUP (a terminal sends them to the whole process group; the driver stops the
workers itself) and die with the driver (``PR_SET_PDEATHSIG``), so even ``kill -9`` of the driver leaves none.

**Threads** (:func:`pinned_threads`): every unit, in every executor and in the driver (whose stages fit the
identification models), runs with BLAS, OpenMP (threadpoolctl) and torch intra-op threads pinned to
:func:`unit_threads` (``training.n_threads``, default 1), whatever ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``
say, so the numbers do not depend on the environment or the executor (a test compares the bytes of the results).
What still decides the numbers (the thread count, the BLAS builds and CPU kernels, the numeric libraries' versions)
is :func:`numerics`, part of every unit's key.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path

from benchmark.run_options import ray_available  # noqa: F401 (re-exported; the one definition)
from benchmark.stages.context import RunContext
from learners.training import available_cpus  # noqa: F401 (re-exported; the one definition)

logger = logging.getLogger(__name__)

EXECUTORS = ("serial", "local", "ray")
#: a unit's (index, record) as each finishes
Results = Iterator[tuple[int, dict]]
#: the signals that end a run cleanly; the command exits with 128 + the signal's number
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: seconds a terminated worker gets to exit before it is killed
STOP_GRACE_S = 3.0


#: what a unit needs in its worker: the run's context, pickled without its log, robot and in-memory caches
UnitContext = RunContext


def compute(ctx: UnitContext, unit) -> dict:
    """Fit, predict and score one unit (see :mod:`benchmark.stages.units`) with its threads pinned; adds its wall
    time."""
    from benchmark.stages import units as units_stage
    from benchmark.stages.windows import data_for

    t0 = time.perf_counter()
    with pinned_threads(unit_threads(ctx.cfg)):  # again per unit: a library loaded since is pinned too
        rec = units_stage.run_unit(ctx, unit, data_for(ctx, unit))
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def died(unit, why: str, simulated: bool) -> dict:
    return {**unit.key(), "status": "failed", "simulated": simulated, "failure": why}


# --- threads ---------------------------------------------------------------------------------------------------------
def unit_threads(cfg: dict) -> int:
    """Threads of every kind a unit (and the driver's stages) runs with: ``training.n_threads`` (None: the CPUs)."""
    n = cfg["training"]["n_threads"]
    return int(n) if n else available_cpus()


def _load_numeric_libraries() -> None:
    """Import what loads the BLAS / OpenMP runtimes, so that threadpoolctl sees (and pins) them."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401 - scipy ships its own OpenBLAS
    import torch  # noqa: F401 - and torch its OpenMP


@contextlib.contextmanager
def pinned_threads(n: int) -> Iterator[None]:
    """BLAS and OpenMP pools (threadpoolctl) and torch's intra-op threads set to ``n`` inside; restored on exit."""
    import torch
    from threadpoolctl import threadpool_limits

    _load_numeric_libraries()
    before = torch.get_num_threads()
    with threadpool_limits(limits=n):
        if before != n:
            torch.set_num_threads(n)
        try:
            yield
        finally:
            if torch.get_num_threads() != before:
                torch.set_num_threads(before)


#: the packages whose BLAS / OpenMP runtimes compute a unit's numbers (numpy and scipy: least squares, ridge; torch)
NUMERIC_PACKAGES = ("numpy", "scipy", "torch")


def _package_of(filepath: str) -> str:
    """The top-level package a shared library ships in: ``.../site-packages/numpy.libs/libx.so`` -> ``numpy``."""
    parts = Path(filepath).parts
    for i, part in enumerate(parts[:-1]):
        if part in ("site-packages", "dist-packages") and i + 1 < len(parts):
            return parts[i + 1].split(".")[0]
    return ""


@cache
def numerics(n_threads: int) -> dict:
    """What decides a unit's numbers besides its configuration, data and code: the pinned thread count, each BLAS /
    OpenMP runtime (its kind, version and the CPU kernel it selected, e.g. by ``OPENBLAS_CORETYPE``) and the
    versions of the numeric libraries. Part of every unit's key (:meth:`benchmark.experiment.Runner.unit_ident`)."""
    import numpy
    import scipy
    import torch
    from threadpoolctl import threadpool_info

    _load_numeric_libraries()
    # only the runtimes of the libraries a unit computes with: which other pools are loaded (SCS's OpenBLAS through
    # cvxpy, scikit-learn's OpenMP through gpytorch, ...) depends on what the process imported before, not on numbers
    # (and BLAS only: whether torch's OpenMP runtime is listed depends on the import order too; torch's version is in)
    pools = sorted({f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}" for i in threadpool_info()
                    if i.get("user_api") == "blas" and _package_of(i.get("filepath", "")) in NUMERIC_PACKAGES})
    return {"threads": int(n_threads), "pools": pools, "numpy": numpy.__version__, "scipy": scipy.__version__,
            "torch": torch.__version__}


# --- signals ---------------------------------------------------------------------------------------------------------
class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal (a ``KeyboardInterrupt``, so every ``except KeyboardInterrupt`` path treats SIGTERM
    and SIGHUP like Ctrl-C). ``signum``: the signal; :attr:`exit_code` = 128 + signum."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class _Stop:
    """The handlers :func:`stop_on_signals` installs (and re-installs after a library replaced them)."""

    def __init__(self) -> None:
        self.active = False
        self.raised: int | None = None
        self.repeats = 0

    def handler(self, signum: int, frame) -> None:
        if self.raised is None:
            self.raised = signum
            raise RunInterrupted(signum)
        # already stopping, which takes a few seconds: a repeat is noted; a third signal (stopping must have hung)
        # ends the process at once -- finished units are on disk and the OS releases the lock
        self.repeats += 1
        name = signal.Signals(signum).name
        if self.repeats >= 2:
            print(f"{name} again: exiting now", file=sys.stderr, flush=True)
            os._exit(128 + signum)
        print(f"{name}: already stopping the run (a few seconds; once more exits at once)", file=sys.stderr,
              flush=True)

    def install(self) -> None:
        if self.active and threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                signal.signal(s, self.handler)


_STOP = _Stop()


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Inside, SIGINT, SIGTERM and SIGHUP raise :class:`RunInterrupted` (once; repeats are ignored while the run
    stops). Outside the main thread (where Python cannot handle signals) it does nothing. Restores the handlers."""
    if threading.current_thread() is not threading.main_thread() or _STOP.active:
        yield
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    _STOP.active, _STOP.raised, _STOP.repeats = True, None, 0
    _STOP.install()
    try:
        yield
    except KeyboardInterrupt as exc:
        if _STOP.raised is not None and not isinstance(exc, RunInterrupted):
            raise RunInterrupted(_STOP.raised) from exc  # a library (Ray) re-raised it as a bare KeyboardInterrupt
        raise
    finally:
        _STOP.active = False
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def ignore_further_signals() -> None:
    """After an interrupted run, a further SIGINT / SIGTERM / SIGHUP is ignored while the process winds down (a few
    seconds: torch's teardown), so it exits with the interrupt's status rather than dying of the repeat. SIG_IGN,
    unlike a Python handler, outlives the interpreter's own finalisation. For the command's process only."""
    if threading.current_thread() is threading.main_thread():
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Stopping workers is not itself interrupted: a signal during it is ignored (only in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    raised = _STOP.raised
    for s in STOP_SIGNALS:
        signal.signal(s, _STOP.handler if _STOP.active else signal.SIG_IGN)
    _STOP.raised = raised or signal.SIGINT  # the handler only notes signals now
    try:
        yield
    finally:
        _STOP.raised = raised
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


# --- serial ----------------------------------------------------------------------------------------------------------
def run_serial(ctx: UnitContext, units: list, todo: list[int], on_start: Callable[[int], None] | None = None
               ) -> Results:
    for i in todo:
        if on_start is not None:
            on_start(i)
        yield i, compute(ctx, units[i])


# --- local process pool ----------------------------------------------------------------------------------------------
_CTX: UnitContext | None = None  # inherited by forked workers


def _die_with_parent() -> None:
    """Linux: this process gets SIGKILL when the thread that forked it (the driver's main thread) ends."""
    if not sys.platform.startswith("linux"):  # pragma: no cover
        return
    import ctypes

    pr_set_pdeathsig = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    except (OSError, AttributeError):  # pragma: no cover - no prctl: workers are still stopped by the driver
        pass


def _init_worker(n_threads: int, parent: int) -> None:
    """A pool worker: signals left to the driver (SIGINT, SIGHUP ignored; SIGTERM ends it), dies with the driver,
    threads pinned for the process (and again around each unit)."""
    import torch
    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    if os.getppid() != parent:  # the driver died before prctl took effect
        os._exit(1)
    _load_numeric_libraries()
    threadpool_limits(limits=n_threads)
    torch.set_num_threads(n_threads)


def _work(unit) -> dict:
    return compute(_CTX, unit)


def _wait_dead(procs: list, timeout_s: float) -> None:
    """Poll until every process of ``procs`` has exited, at most ``timeout_s`` seconds (``join`` with a timeout was
    seen to return while a terminated worker was still alive)."""
    deadline = time.monotonic() + timeout_s
    while any(p.is_alive() for p in procs) and time.monotonic() < deadline:
        time.sleep(0.02)


class _Pool:
    """A fork-based ``ProcessPoolExecutor`` that knows its worker processes (those of
    ``multiprocessing.active_children()`` that it started) so that :meth:`stop` can end them at once."""

    def __init__(self, n: int, n_threads: int) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._mp = mp
        self._before = set(mp.active_children())
        self._seen: set = set()
        self.executor = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork"),
                                            initializer=_init_worker, initargs=(n_threads, os.getpid()))

    def workers(self) -> list:
        """The pool's live worker processes (every one seen so far is remembered, so :meth:`stop` ends them all)."""
        found = [p for p in self._mp.active_children() if p not in self._before]
        self._seen.update(found)
        return found

    def stop(self) -> float:
        """Cancel the queued units, terminate the workers (SIGTERM), kill what is left after :data:`STOP_GRACE_S`;
        returns the seconds it took."""
        t0 = time.perf_counter()
        with _signals_held():
            self.workers()
            procs = [p for p in self._seen if p.is_alive()]
            self.executor.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            _wait_dead(procs, STOP_GRACE_S)
            for p in procs:
                if p.is_alive():
                    p.kill()
            _wait_dead(procs, 1.0)
        return time.perf_counter() - t0


def run_local(ctx: UnitContext, units: list, todo: list[int], workers: int | None = None) -> Results:
    """The pool; a broken pool (a worker died) fails every unit in it, so each of those is retried once *alone*
    in a fresh one-worker pool: the unit that killed its worker is failed, the others finish. On an interrupt
    (:class:`RunInterrupted`, or the generator closed) the workers are stopped before the exception goes on."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    global _CTX
    _CTX = ctx
    n_threads = unit_threads(ctx.cfg)
    n = max(1, min(workers or available_cpus(), len(todo)))
    if workers and workers > n:
        logger.info(f"--workers {workers}: capped at {n} (the units to compute)")
    broken: list[int] = []
    try:
        pool = _Pool(n, n_threads)
        try:
            futs = {pool.executor.submit(_work, units[i]): i for i in todo}
            left = set(futs)
            while left:
                done, left = wait(left, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        yield futs[f], f.result()
                    except BrokenProcessPool:
                        broken.append(futs[f])
        except BaseException:
            took = pool.stop()
            logger.info(f"stopped {n} worker(s) in {took:.1f} s")
            raise
        pool.executor.shutdown(wait=True)
        for i in sorted(broken):
            logger.warning(f"a worker died; retrying {units[i].label()} alone")
            solo = _Pool(1, n_threads)
            try:
                rec = solo.executor.submit(_work, units[i]).result()
            except BrokenProcessPool:
                rec = died(units[i], "worker process died twice while running this unit (killed or crashed)",
                           ctx.dataset.simulated)
            except BaseException:
                solo.stop()
                raise
            solo.executor.shutdown(wait=True)
            yield i, rec
    finally:
        _CTX = None


# --- ray -----------------------------------------------------------------------------------------------------------


def run_ray(ctx: UnitContext, units: list, todo: list[int], address: str | None = None,
            num_cpus: int | None = None, task: Callable[[UnitContext, object], dict] | None = None) -> Results:
    """Units as Ray tasks. A task whose worker or node died (killed, out of memory) is resubmitted once by the
    driver, then failed; an exception inside a task fails its unit at once (Ray's own
    ``max_retries`` is 0: its retry races with a cancel inside Ray's C++ core and aborts the driver, ray-project/ray
    PR 54785). On an interrupt a Ray instance started for the run is shut down, which ends its workers; on an
    existing cluster the tasks are force-cancelled and given :data:`STOP_GRACE_S` to settle before the driver
    disconnects. ``task``: what a worker runs for a unit (default :func:`compute`)."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("executor 'ray' needs Ray: pip install -e '.[ray]'") from exc
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus or available_cpus(), include_dashboard=False, log_to_driver=False)
        started = True
        _STOP.install()  # ray.init replaces the SIGTERM handler with a sys.exit that dumps Ray's C++ stacks
    owned = started and not address
    gpus = 1 if ctx.cfg["training"]["device"] == "cuda" else 0
    remote = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=0)(task or _ray_task)
    futs: dict = {}
    tries: dict[int, int] = {}
    try:
        ref = ray.put(ctx)
        futs = {remote.remote(ref, units[i]): i for i in todo}
        left = list(futs)
        while left:
            done, left = ray.wait(left, num_returns=1)
            i = futs[done[0]]
            try:
                rec = ray.get(done[0])
            except (ray.exceptions.RayTaskError, ray.exceptions.TaskCancelledError) as exc:
                rec = died(units[i], f"ray task failed: {type(exc).__name__}", ctx.dataset.simulated)
            except ray.exceptions.RayError as exc:  # its worker or node died (killed, out of memory): once more
                tries[i] = tries.get(i, 0) + 1
                if tries[i] == 1:
                    logger.warning(f"a Ray task died ({type(exc).__name__}); retrying {units[i].label()} once")
                    again = remote.remote(ref, units[i])
                    futs[again] = i
                    left.append(again)
                    continue
                rec = died(units[i], f"ray task failed after its retry: {type(exc).__name__}",
                           ctx.dataset.simulated)
            yield i, rec
    except BaseException:
        t0 = time.perf_counter()
        with _signals_held():
            if owned:
                ray.shutdown()  # the instance is the run's own: shutting it down ends every worker
                started = False
            else:
                for f in futs:
                    with contextlib.suppress(Exception):
                        ray.cancel(f, force=True)
                with contextlib.suppress(Exception):
                    ray.wait(list(futs), num_returns=len(futs), timeout=STOP_GRACE_S)
        logger.info(f"stopped the Ray tasks in {time.perf_counter() - t0:.1f} s")
        raise
    finally:
        if started:
            ray.shutdown()


def _ray_task(ctx: UnitContext, unit) -> dict:
    return compute(ctx, unit)
