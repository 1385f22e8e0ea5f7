"""Executors: how the units of a run are computed. Workers only compute; the driver alone writes unit files.

* ``serial``: one after another in this process.
* ``local`` (default): a fork-based process pool, one worker per CPU, one torch thread per worker. A worker that dies
  mid-unit (killed, out of memory) breaks the pool: the pool is rebuilt and the units in flight are retried once,
  then marked failed. Ctrl-C terminates the workers (no orphans) and keeps the finished units.
* ``ray``: units as Ray tasks (one CPU each, a GPU where training uses one) on an existing cluster (``ray_address``,
  e.g. ``"auto"``) or on a local Ray instance started for the run. The data a unit needs (the splits) is put into the
  object store once; a task that dies is retried once by Ray (``max_retries=1``), then marked failed.

Every executor calls :func:`compute` with the same :class:`UnitContext`, and every unit trains with the configured
``training.n_threads`` threads, so per-unit numbers are the same whichever executor ran them (a test compares them).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

EXECUTORS = ("serial", "local", "ray")
#: a unit's (index, record) as each finishes
Results = Iterator[tuple[int, dict]]


@dataclass
class UnitContext:
    """What a unit needs, and nothing that cannot travel to another process: the configuration, the dataset plugin,
    the splits and their ids. The robot model is rebuilt from the plugin where it is used."""

    cfg: dict
    dataset: object
    splits: dict
    data_ids: dict
    trace_split: str
    _robot: object = field(default=None, repr=False)
    _windows: object = field(default=None, repr=False)

    @property
    def robot(self):
        if self._robot is None:
            self._robot = self.dataset.robot(self.cfg)
        return self._robot

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_robot": None, "_windows": None}


def compute(ctx: UnitContext, unit) -> dict:
    """Fit, predict and score one unit (see :mod:`benchmark.stages.units`); adds its wall time."""
    from benchmark.stages import units as units_stage
    from benchmark.stages.windows import data_for

    t0 = time.perf_counter()
    rec = units_stage.run_unit(ctx, unit, data_for(ctx, unit))
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def died(unit, why: str, simulated: bool) -> dict:
    return {**unit.key(), "status": "failed", "simulated": simulated, "failure": why}


def available_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --- serial ----------------------------------------------------------------------------------------------------------
def run_serial(ctx: UnitContext, units: list, todo: list[int], on_start: Callable[[int], None] | None = None
               ) -> Results:
    for i in todo:
        if on_start is not None:
            on_start(i)
        yield i, compute(ctx, units[i])


# --- local process pool ----------------------------------------------------------------------------------------------
_CTX: UnitContext | None = None  # inherited by forked workers


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def _work(unit) -> dict:
    return compute(_CTX, unit)


def _pool(n: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork"), initializer=_init_worker)


def _kill(pool) -> None:
    for p in list(getattr(pool, "_processes", None) or {}.values()):
        p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def run_local(ctx: UnitContext, units: list, todo: list[int], workers: int | None = None, log=print) -> Results:
    """The pool; a broken pool (a worker died) fails every unit in it, so each of those is retried once *alone*
    in a fresh one-worker pool: the unit that killed its worker is failed, the others finish."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    global _CTX
    _CTX = ctx
    n = workers or max(1, min(len(todo), available_cpus()))
    broken: list[int] = []
    try:
        pool = _pool(n)
        try:
            futs = {pool.submit(_work, units[i]): i for i in todo}
            left = set(futs)
            while left:
                done, left = wait(left, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        yield futs[f], f.result()
                    except BrokenProcessPool:
                        broken.append(futs[f])
        except BaseException:
            _kill(pool)
            raise
        pool.shutdown(wait=True)
        for i in sorted(broken):
            log(f"a worker died; retrying {units[i].label()} alone")
            solo = _pool(1)
            try:
                rec = solo.submit(_work, units[i]).result()
            except BrokenProcessPool:
                rec = died(units[i], "worker process died twice while running this unit (killed or crashed)",
                           ctx.dataset.simulated)
            except BaseException:
                _kill(solo)
                raise
            solo.shutdown(wait=True)
            yield i, rec
    finally:
        _CTX = None


# --- ray -----------------------------------------------------------------------------------------------------------
def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def run_ray(ctx: UnitContext, units: list, todo: list[int], address: str | None = None, num_cpus: int | None = None,
            log=print) -> Results:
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
    gpus = 1 if ctx.cfg["training"]["device"] == "cuda" else 0
    remote = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=1)(_ray_task)
    try:
        ref = ray.put(ctx)
        futs = {remote.remote(ref, units[i]): i for i in todo}
        left = list(futs)
        while left:
            done, left = ray.wait(left, num_returns=1)
            i = futs[done[0]]
            try:
                yield i, ray.get(done[0])
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayTaskError,
                    ray.exceptions.TaskCancelledError) as exc:
                yield i, died(units[i], f"ray task failed after its retry: {type(exc).__name__}",
                              ctx.dataset.simulated)
    except BaseException:
        for f in futs:
            ray.cancel(f, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def _ray_task(ctx: UnitContext, unit) -> dict:
    import torch

    torch.set_num_threads(int(ctx.cfg["training"]["n_threads"] or 1))
    return compute(ctx, unit)
