"""Executors: how the units of a run are computed. Workers only compute; the driver alone writes unit files.

:data:`EXECUTORS` maps each name (``--executor``, config key ``executor``) to its run function; all have one
signature (:data:`~benchmark.executors.base.RunUnits`: context, units, the indices to compute, :class:`Options`)
and yield ``(index, record)`` as each unit finishes:

* ``serial``: one after another in this process (:mod:`benchmark.executors.serial`).
* ``local`` (default): a fork-based process pool, one worker per CPU, never more workers than units; a single unit
  runs in this process. A worker that dies mid-unit gets its unit retried once alone, then failed
  (:mod:`benchmark.executors.pool`, which also says why the project has a pool of its own).
* ``ray``: units as Ray tasks on an existing cluster or on a local instance started for the run; a task whose
  worker dies is resubmitted once by the driver, then failed (:mod:`benchmark.executors.ray_tasks`).

The rest, by concern: :mod:`~benchmark.executors.signals` (SIGINT, SIGTERM, SIGHUP end a run cleanly under every
executor: :func:`stop_on_signals`, :class:`RunInterrupted`), :mod:`~benchmark.executors.fingerprint` (threads
pinned in every unit and the driver, and :func:`numerics`, what else decides the numbers, in every unit's key),
:mod:`~benchmark.executors.base` (:func:`compute`, one unit's work). Every name is re-exported here.

A unit's work is this module's :func:`compute`, looked up when a run starts (unless :attr:`Options.task` names
another), so replacing ``benchmark.executors.compute`` (a test that forbids refitting) reaches every executor.
"""

from __future__ import annotations

from benchmark.cli_checks import ray_available  # the one definition
from benchmark.executors import pool, ray_tasks, serial
from benchmark.executors.base import (
    Options,
    Results,
    RunUnits,
    Task,
    UnitContext,
    compute,
    died,
)
from benchmark.executors.fingerprint import NUMERIC_PACKAGES, _package_of, numerics, pinned_threads, unit_threads
from benchmark.executors.pool import _Pool
from benchmark.executors.signals import (
    STOP_GRACE_S,
    STOP_SIGNALS,
    RunInterrupted,
    ignore_further_signals,
    stop_on_signals,
)
from learners.threads import available_cpus  # the one definition

__all__ = [
    "EXECUTORS", "NUMERIC_PACKAGES", "STOP_GRACE_S", "STOP_SIGNALS", "Options", "Results", "RunInterrupted",
    "RunUnits", "Task", "UnitContext", "_Pool", "_package_of", "available_cpus", "compute", "died",
    "ignore_further_signals", "numerics", "pinned_threads", "ray_available", "run_local", "run_ray", "run_serial",
    "stop_on_signals", "unit_threads",
]


#: the options of a run function called without any
_DEFAULTS = Options()


def _task(opts: Options) -> Task:
    """What computes a unit: ``opts.task``, else this module's :func:`compute` as it is now."""
    return opts.task or compute


def run_serial(ctx: UnitContext, units: list, todo: list[int], opts: Options = _DEFAULTS) -> Results:
    """The ``serial`` executor (:mod:`benchmark.executors.serial`)."""
    return serial.run(ctx, units, todo, opts, _task(opts))


def run_local(ctx: UnitContext, units: list, todo: list[int], opts: Options = _DEFAULTS) -> Results:
    """The ``local`` executor (:mod:`benchmark.executors.pool`); one unit (or none) runs in this process, where a
    pool would only add its start-up."""
    if len(todo) <= 1:
        return serial.run(ctx, units, todo, opts, _task(opts))
    return pool.run(ctx, units, todo, opts, _task(opts))


def run_ray(ctx: UnitContext, units: list, todo: list[int], opts: Options = _DEFAULTS) -> Results:
    """The ``ray`` executor (:mod:`benchmark.executors.ray_tasks`)."""
    return ray_tasks.run(ctx, units, todo, opts, _task(opts))


#: executor name -> its run function, one signature for all (:data:`RunUnits`)
EXECUTORS: dict[str, RunUnits] = {"serial": run_serial, "local": run_local, "ray": run_ray}
