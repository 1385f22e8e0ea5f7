"""The benchmark run: units of work, their cache, resume, the executor, and the stages that feed the report.

Stages, in order (data flows one way): dataset -> excitation design -> identification -> predictors on each split,
task and seed (the main tables) -> window sweep -> noise sweep -> paper-preprocessing rows -> tables -> figures and
PDF. The stage code lives in :mod:`benchmark.stages`; dataset facts come from the plugin (:mod:`benchmark.datasets`).

A *unit* is one predictor trained with one seed on one split/task/window/noise scale/filter and evaluated on that
split's test windows. Its result is a checked JSON record (:mod:`benchmark.cache`) in ``<out>/units/`` named by the
hash of everything that determines it: the unit, the training settings, the predictor options, the dataset id, the
longest window of the run (it decides the evaluated samples), the acceleration filter's cut-off and the hash of the
source code the unit runs; beside it, the fitted predictor and the test predictions (:mod:`benchmark.artifacts`).
The metrics, traces and detection scores are computed from those files after the units (stage ``scoring``,
:mod:`benchmark.stages.score`), so they are not part of the key: a new metric or another detector rescores a
finished run without refitting. A rerun reuses every record that is whole, belongs to its unit and whose files hash
to the names it holds (a truncated, foreign or edited record or file is named, discarded and its unit recomputed),
so an interrupted benchmark resumes from what it finished. Failed units are never cached and never results: they
are reported, the other units go on, and the run exits non-zero.

Executors (``--executor``, config key ``executor``; :mod:`benchmark.executors`): ``serial``, ``local`` (default: a
process pool, one worker per CPU) or ``ray`` (a Ray cluster). Workers only compute; the driver alone writes the unit
files, so a run started on one executor resumes on another. A worker that dies mid-unit gets its unit retried once,
then marked failed. Per-unit numbers do not depend on the executor.

Honesty rules enforced here: within one (split, task, window, noise scale) every predictor is scored on the same
test windows; targets of all windows start at the same sample of each clip (the longest window of the sweep), so
the window sweep compares equal samples too; persistence is always a row of the forecast tables.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from benchmark import cache as cache_mod
from benchmark import config as config_mod
from benchmark.data.schema import BadInputError
from benchmark.executors import EXECUTORS
from benchmark.paths import REPO_ROOT
from identification.files import atomic_write_json
from learners.training import DEVICES

logger = logging.getLogger(__name__)

DEFAULT_OUT = REPO_ROOT / "reports" / "out"


@dataclass(frozen=True)
class Unit:
    """One predictor x seed x split x task x window x noise scale x acceleration filter."""

    group: str  # "main" | "window_sweep" | "noise_sweep" | "size_sweep" | "paper_filter"
    split: str
    task: str
    predictor: str
    seed: int
    window: int
    noise_scale: float
    filter: str
    #: training clips of a size-sweep unit (:mod:`benchmark.size_sweep`); 0: the split's own
    train_clips: int = 0

    def key(self) -> dict:
        """The unit's fields (``train_clips`` only where set, so the key of every other unit is as before)."""
        out = asdict(self)
        if not self.train_clips:
            del out["train_clips"]
        return out

    def label(self) -> str:
        return (f"{self.split[:22]} {self.task[:16]} {self.predictor} s{self.seed} w{self.window} "
                f"x{self.noise_scale:g}" + ("" if self.group != "paper_filter" else f" {self.filter}")
                + (f" n{self.train_clips}" if self.train_clips else ""))


def enumerate_units(cfg: dict, dataset=None, loaded: dict | None = None) -> list[Unit]:
    """Every unit the configuration asks for, main tables first (duplicates across groups removed); ``loaded``
    (the base variant's loaded splits, ``{name: Split}``) decide the size sweep's units (none without them)."""
    from benchmark import datasets, size_sweep

    ds = dataset or datasets.get(cfg["dataset"])
    splits = ds.split_names(cfg)
    default = ds.default_split(cfg)
    s0 = float(ds.base_variant(cfg))
    units: list[Unit] = []
    for split in splits:
        for task in cfg["tasks"]:
            for name in cfg["predictors"][task]:
                for seed in cfg["seeds"]:
                    units.append(Unit("main", split, task, name, seed, cfg["window"], s0, cfg["accel_filter"][task]))
    ws = cfg["window_sweep"]
    if ws["enabled"]:
        for w in ws["windows"]:
            for name in ws["predictors"]:
                for seed in ws["seeds"]:
                    units.append(Unit("window_sweep", ws["split"] if ws["split"] in splits else default, ws["task"],
                                      name, seed, w, s0, cfg["accel_filter"][ws["task"]]))
    ns = cfg["noise_sweep"]
    if ns["enabled"] and len(ds.variants(cfg)) > 1:
        for s in ns["scales"]:
            for name in ns["predictors"]:
                for seed in ns["seeds"]:
                    units.append(Unit("noise_sweep", ns["split"], ns["task"], name, seed, cfg["window"], float(s),
                                      cfg["accel_filter"][ns["task"]]))
    if loaded is not None:
        units += [Unit(size_sweep.GROUP, split, task, name, seed, cfg["window"], s0, cfg["accel_filter"][task], n)
                  for split, task, name, seed, n in size_sweep.sweep_plan(cfg, loaded, default)]
    pp = cfg["paper_preprocessing"]
    if pp["enabled"]:
        for split in splits:
            for task in pp["tasks"]:
                if task not in cfg["tasks"] or cfg["accel_filter"][task] == "zero_phase":
                    continue
                for name in pp["predictors"]:
                    for seed in cfg["seeds"]:
                        units.append(Unit("paper_filter", split, task, name, seed, cfg["window"], s0, "zero_phase"))
    seen, out = set(), []
    for u in units:
        k = (u.split, u.task, u.predictor, u.seed, u.window, u.noise_scale, u.filter, u.train_clips)
        if k not in seen:
            seen.add(k)
            out.append(u)
    return out


def machine_info() -> str:
    return f"{platform.node()} {platform.machine()} {os.cpu_count()} cpu, {platform.python_version()}"


def versions() -> str:
    import casadi
    import cvxpy
    import pinocchio
    import torch

    return (f"numpy {np.__version__}, torch {torch.__version__}, pinocchio {pinocchio.__version__}, "
            f"casadi {casadi.__version__}, cvxpy {cvxpy.__version__}")


class Runner:
    """Runs the stages of one configuration into ``out_dir``."""

    def __init__(self, cfg: dict, out_dir: Path = DEFAULT_OUT, resume: bool = True,
                 executor: str | None = None, workers: int | None = None) -> None:
        from benchmark import datasets

        self.cfg = cfg
        self.out = Path(out_dir)
        self.resume = resume
        self.executor = executor or cfg["executor"]
        if self.executor not in EXECUTORS:
            raise config_mod.ConfigError(f"executor {self.executor!r}; expected one of {', '.join(EXECUTORS)}")
        self.workers = workers
        self.stage_times: dict[str, float] = {}
        self.dataset = datasets.get(cfg["dataset"])
        self.simulated = self.dataset.simulated
        self.n_cached = 0  # units read from the cache (resumed) rather than computed in this run
        self.n_failed = 0
        self._ctx = None
        self.splits: dict | None = None  # split name -> its Split, set by the dataset stage (_load_dataset)
        self.data_ids: dict | None = None

    @property
    def robot(self):
        """The dataset's nominal model (the classical predictors' prior), built once."""
        return self.context().robot

    def context(self):
        """The :class:`~benchmark.stages.context.RunContext` the stages (and the units' workers) receive."""
        from benchmark import executors
        from benchmark.stages.context import RunContext

        ctx = self._ctx
        splits, ids = self.splits, self.data_ids
        if ctx is None or ctx.splits is not splits or ctx.data_ids is not ids:
            ctx = self._ctx = RunContext(
                cfg=self.cfg, dataset=self.dataset, splits=splits, data_ids=ids, out=self.out,
                resume=self.resume, numerics=executors.numerics(executors.unit_threads(self.cfg)),
                _robot=None if ctx is None else ctx._robot)
        return ctx

    # --- stage timing --------------------------------------------------------------------------------------------
    def _stage(self, name: str, fn, *args, **kw):
        t0 = time.perf_counter()
        logger.info(f"== stage {name} ==")
        out = fn(*args, **kw)
        self.stage_times[name] = self.stage_times.get(name, 0.0) + time.perf_counter() - t0
        return out

    # --- units -----------------------------------------------------------------------------------------------------
    def unit_ident(self, unit: Unit) -> dict:
        """The unit's cache key (:meth:`benchmark.stages.context.RunContext.unit_ident`)."""
        return self.context().unit_ident(unit)

    def unit_path(self, unit: Unit) -> Path:
        return self.context().unit_path(unit)

    def _finish(self, unit: Unit, rec: dict, bar) -> dict:
        if rec.get("status") == "failed":
            self.n_failed += 1
            logger.warning(f"unit FAILED: {unit.label()}: {rec.get('failure')}")
        else:
            from benchmark.stages import score as score_stage
            from benchmark.stages.units import OUTPUTS

            outs = rec.get(OUTPUTS) or {}
            mae = float(np.abs(outs["pred"] - outs["y"]).mean(axis=0).sum()) if outs else float("nan")
            rec = score_stage.store(self.context(), unit, rec)
            cache_mod.save_checked(self.unit_path(unit), self.unit_ident(unit), rec)
            logger.info(f"unit done: {unit.label()} [{rec.get('status')}] sum MAE "
                        f"{mae:.3f} Nm in {rec.get('wall_s', 0.0):.1f} s")
        bar.update(1)
        bar.set_postfix_str(f"failed {self.n_failed}")
        return rec

    def load_unit(self, unit: Unit) -> dict | None:
        """The unit's stored record when it and the files it names are whole (:mod:`benchmark.artifacts`); else
        None (a bad record or file is named in the log and the record removed: the unit is recomputed)."""
        from benchmark import artifacts

        path = self.unit_path(unit)
        rec = cache_mod.load_checked(path, self.unit_ident(unit))
        if rec is None:
            return None
        why = artifacts.check(self.out, rec.get("artifacts"))
        if why is not None:
            logger.warning(f"cache: discarding {path} -- {why}; recomputing")
            path.unlink(missing_ok=True)
            return None
        return rec

    def run_units(self, units: list[Unit]) -> list[dict]:
        from benchmark import executors

        records: dict[int, dict] = {}
        todo: list[int] = []
        for i, unit in enumerate(units):
            if self.resume:
                rec = self.load_unit(unit)
                if rec is not None:
                    records[i] = rec
                    self.n_cached += 1
                    continue
            todo.append(i)
        logger.info(f"{len(units)} units: {self.n_cached} from the cache, {len(todo)} to compute "
                    f"({self.executor} executor)")
        bar = tqdm(total=len(units), initial=self.n_cached, desc="units", unit="unit", file=sys.stderr,
                   dynamic_ncols=True)
        opts = executors.Options(workers=self.workers, ray_address=self.cfg["ray"]["address"] or None,
                                 on_start=lambda i: bar.set_description_str(units[i].label()[:60]))
        it = EXECUTORS[self.executor](self.context(), units, todo, opts)
        try:
            for i, rec in it:
                records[i] = self._finish(units[i], rec, bar)
        finally:
            it.close()  # an interrupt in the loop body stops the executor's workers now, not at garbage collection
            bar.close()
        return [records[i] for i in range(len(units))]

    # --- the whole run -------------------------------------------------------------------------------------------
    def run(self) -> Path:
        """The whole run. SIGINT, SIGTERM and SIGHUP raise :class:`benchmark.executors.RunInterrupted` (workers
        stopped, finished units kept, lock released); threads pinned in this process as in every worker."""
        from benchmark import executors

        with executors.stop_on_signals(), executors.pinned_threads(executors.unit_threads(self.cfg)):
            self.check_inputs()  # a bad dataset file fails here: no lock taken, no earlier output touched
            with cache_mod.RunLock(self.out):
                return self._run()

    def _run(self) -> Path:
        from benchmark.stages import identification as ident_stage
        from benchmark.stages import latency as latency_stage
        from benchmark.stages import score as score_stage
        from benchmark.stages import summary as summary_stage
        from benchmark.stages import tabulate
        from benchmark.stages.results import RunResults
        from reports.build import build

        t_start = time.perf_counter()
        started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        self.out.mkdir(parents=True, exist_ok=True)
        results = RunResults(dataset=self.dataset.describe())
        ctx = self.context()
        results.dataset_summary = self.dataset.summary(self.cfg) or None
        design = None
        if self.cfg["excitation"]["enabled"]:
            excitation = self._stage("excitation", ident_stage.excitation_stage, ctx)
            results.excitation, design = excitation.entry, excitation.design
        if self.cfg["identification"]["enabled"]:
            results.identification = self._stage("identification", ident_stage.identification_stage, ctx, design)
        units = enumerate_units(self.cfg, self.dataset, self.splits[ctx.base_variant])
        logger.info(f"{len(units)} units of work ({sum(u.group == 'main' for u in units)} for the main tables)")
        records = self._stage("predictors", self.run_units, units)
        records = self._stage("scoring", score_stage.score_records, ctx, units, records)
        results.records = records
        results.noise_floor = tabulate.noise_floors(ctx)
        # the earlier run's results.json stays until this run has every unit; the tables and the report are
        # rewritten from here on, so it goes now (never a stale result beside new tables) and comes back whole
        (self.out / "results.json").unlink(missing_ok=True)
        results.tables = self._stage("tables", tabulate.tables_stage, ctx, records, results.noise_floor)
        if self.cfg["detection"]["enabled"]:
            from benchmark.stages import detection as detection_stage

            results.detection = self._stage("detection", detection_stage.detection_stage, ctx, records)
        results.traces = self._stage("traces", tabulate.traces_stage, ctx, records)
        results.latency = self._stage("latency", latency_stage.latency_stage, ctx, records)
        results.summary = summary_stage.write_summary(ctx, results.tables.aggregate, records, results.noise_floor)
        results.run = {
            "profile": self.cfg["profile"], "dataset": self.cfg["dataset"], "simulated": self.simulated,
            "label": self.dataset.label, "config": self.cfg, "config_hash": config_mod.config_hash(self.cfg),
            "seeds": self.cfg["seeds"], "window": self.cfg["window"], "base_variant": ctx.base_variant,
            "filters": self.cfg["accel_filter"],
            "started": started, "machine": machine_info(), "versions": versions(), "executor": self.executor,
            "code_version": cache_mod.code_version(), "stage_times": self.stage_times,
            "wall_s": time.perf_counter() - t_start, "units_total": len(records), "units_cached": self.n_cached,
            "units_failed": self.n_failed,
            "units_compute_s": float(sum(r.get("fit_s", 0.0) + r.get("predict_s", 0.0) for r in records)),
        }
        atomic_write_json(self.out / "results.json", results.to_json())
        t0 = time.perf_counter()
        pdf = build(self.out)  # the PDF shows the stage times up to the report; results.json gets the report's too
        self.stage_times["report"] = time.perf_counter() - t0
        results.run["stage_times"] = self.stage_times
        results.run["wall_s"] = time.perf_counter() - t_start
        atomic_write_json(self.out / "results.json", results.to_json())
        logger.info("\nwall time per stage:")
        for k, v in self.stage_times.items():
            logger.info(f"  {k:<16} {v:8.1f} s")
        logger.info(f"  {'total':<16} {results.run['wall_s']:8.1f} s")
        if self.n_failed:
            logger.warning(f"{self.n_failed} unit(s) FAILED (see the report's failure page); exit status 1")
        logger.info(f"report: {pdf}")
        return pdf

    def _load_dataset(self) -> None:
        self.splits, self.data_ids = {}, {}
        from benchmark import size_sweep

        for s in self.dataset.variants(self.cfg):
            self.splits[s], self.data_ids[s] = self.dataset.load(self.cfg, s)
        size_sweep.attach_pools(self.dataset, self.cfg, self.splits[self.dataset.base_variant(self.cfg)])

    def check_inputs(self) -> None:
        """The dataset stage, run once before the run takes its lock or touches its output folder: the robot and
        every dataset file (for a folder: every clip, the URDF, gains, splits and the identification clips) loaded
        and checked, so a bad file raises here (:class:`~benchmark.data.schema.BadInputError` or
        :class:`~benchmark.config.ConfigError`, exit status 2) and an earlier result stays as it was."""
        if self.splits is None:
            _ = self.robot
            self._stage("dataset", self._load_dataset)


def cli_main(argv: list[str] | None = None) -> int:
    from benchmark.logs import configure_logging

    configure_logging()
    from benchmark import datasets

    ap = argparse.ArgumentParser(prog="python -m benchmark run", description="Run the torquebench benchmark.")
    ap.add_argument("--profile", default="paper",
                    help=f"profile name ({', '.join(config_mod.profiles())}) or a JSON path")
    ap.add_argument("--config", default=None, help="a JSON file of overrides")
    ap.add_argument("--dataset", default=None,
                    help=f"dataset: {', '.join(datasets.names())}, or a dataset folder (default: the profile's)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key "
                    "(VALUE is JSON; a bare word is a string)")
    ap.add_argument("--out", default=None, help="output folder (default reports/out, reports/out/<dataset>)")
    ap.add_argument("--executor", default=None, choices=EXECUTORS, help="how units run (default: config 'executor')")
    ap.add_argument("--workers", type=int, default=None, help="processes of the local executor, CPUs of a local "
                    "Ray instance (default: the CPUs)")
    ap.add_argument("--ray-address", default=None, help="Ray cluster address ('auto' for a running cluster; "
                    "default: config ray.address, else a local instance)")
    ap.add_argument("--device", default=None, choices=DEVICES,
                    help="where networks train (default: config training.device, cpu)")
    ap.add_argument("--no-resume", action="store_true", help="recompute every unit even if cached")
    args = ap.parse_args(argv)
    overrides = list(args.set)
    if args.dataset:
        overrides.insert(0, f"dataset={json_str(args.dataset)}")
    if args.executor:
        overrides.append(f"executor={json_str(args.executor)}")
    if args.ray_address:
        overrides.append(f"ray.address={json_str(args.ray_address)}")
    if args.device:
        overrides.append(f"training.device={json_str(args.device)}")
    try:
        cfg = config_mod.load(args.profile, args.config, overrides)
    except config_mod.ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        out = Path(args.out)
    else:
        ds = datasets.get(cfg["dataset"])
        out = DEFAULT_OUT if ds.default_output else DEFAULT_OUT / (
            cfg["dataset"] if cfg["dataset"] in datasets.names() else Path(cfg["dataset"]).name)
    from benchmark import cli_checks

    try:  # options config validation cannot see: before any stage, before the lock
        cli_checks.check_writable_dir(out, "--out")
        cli_checks.check_device(cfg["training"]["device"])
        if cfg["executor"] == "ray":
            cli_checks.check_ray(cfg["ray"]["address"])
        workers = cli_checks.check_workers(args.workers, cfg["executor"], cfg["ray"]["address"])
    except config_mod.ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        runner = Runner(cfg, out, resume=not args.no_resume, workers=workers)
        runner.run()
    except (config_mod.ConfigError, BadInputError) as exc:  # a bad dataset file, before any stage ran
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except cache_mod.RunLocked as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP (benchmark.executors.RunInterrupted)
        import shlex

        from benchmark.executors import ignore_further_signals

        code = getattr(exc, "exit_code", 130)
        ignore_further_signals()
        again = shlex.join(["python", "-m", "benchmark", "run", *(sys.argv[2:] if argv is None else argv)])
        print(f"interrupted ({signal_name(code - 128)}): finished units are kept in {out / 'units'}; to resume, "
              f"rerun: {again}", file=sys.stderr)
        return code
    return 1 if runner.n_failed else 0


def signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def json_str(s: str) -> str:
    import json

    return json.dumps(s)
