"""The benchmark run: units of work, their cache, resume, and the stages that feed the report.

Stages, in order (data flows one way): dataset -> excitation design -> identification -> predictors on each split,
task and seed (the main tables) -> window sweep -> noise sweep -> tables -> figures and PDF.

A *unit* is one predictor trained with one seed on one split/task/window/noise scale and evaluated on that split's
test windows. Its result is a JSON file in ``<out>/units/`` named by the hash of everything that determines it
(unit key, training budget, predictor options, dataset manifest, code version). A rerun skips every unit whose file
exists, so an interrupted benchmark resumes from what it finished; all files are written atomically.

Honesty rules enforced here: within one (split, task, window, noise scale) every predictor is scored on the same
test windows; targets of all windows start at the same sample of each clip (the longest window of the sweep), so
the window sweep compares equal samples too; persistence is always a row of the forecast tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from benchmark import config as config_mod
from benchmark.store import REPO_ROOT, atomic_write_json

CODE_VERSION = "1"  # bump when a change invalidates cached unit results
DEFAULT_OUT = REPO_ROOT / "reports" / "out"


@dataclass(frozen=True)
class Unit:
    """One predictor x seed x split x task x window x noise scale."""

    group: str  # "main" | "window_sweep" | "noise_sweep"
    split: str
    task: str
    predictor: str
    seed: int
    window: int
    noise_scale: float
    filter: str

    def key(self) -> dict:
        return asdict(self)


def enumerate_units(cfg: dict) -> list[Unit]:
    """Every unit the configuration asks for, main tables first (duplicates across groups removed)."""
    from benchmark.workload import UR10E_SPLIT

    twin = cfg["dataset"] == "twin"
    units: list[Unit] = []
    for split in cfg["splits"] if twin else [UR10E_SPLIT]:
        for task in cfg["tasks"]:
            for name in cfg["predictors"][task]:
                for seed in cfg["seeds"]:
                    units.append(Unit("main", split, task, name, seed, cfg["window"], cfg["twin"]["noise_scale"],
                                      cfg["accel_filter"][task]))
    ws = cfg["window_sweep"]
    if ws["enabled"]:
        for w in ws["windows"]:
            for name in ws["predictors"]:
                for seed in ws["seeds"]:
                    units.append(Unit("window_sweep", ws["split"] if twin else UR10E_SPLIT, ws["task"], name, seed, w,
                                      cfg["twin"]["noise_scale"], cfg["accel_filter"][ws["task"]]))
    ns = cfg["noise_sweep"]
    if ns["enabled"] and cfg["dataset"] == "twin":
        for s in ns["scales"]:
            for name in ns["predictors"]:
                for seed in ns["seeds"]:
                    units.append(Unit("noise_sweep", ns["split"], ns["task"], name, seed, cfg["window"], float(s),
                                      cfg["accel_filter"][ns["task"]]))
    seen, out = set(), []
    for u in units:
        k = (u.split, u.task, u.predictor, u.seed, u.window, u.noise_scale, u.filter)
        if k not in seen:
            seen.add(k)
            out.append(u)
    return out


def max_window(cfg: dict) -> int:
    ws = cfg["window_sweep"]
    return max([cfg["window"]] + (list(ws["windows"]) if ws["enabled"] else []))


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

    def __init__(self, cfg: dict, out_dir: Path = DEFAULT_OUT, resume: bool = True, log=print) -> None:
        self.cfg = cfg
        self.out = Path(out_dir)
        self.resume = resume
        self.log = log
        self.stage_times: dict[str, float] = {}
        self.simulated = cfg["dataset"] == "twin"
        self.n_cached = 0  # units read from the cache (resumed) rather than computed in this run

    # --- stage timing --------------------------------------------------------------------------------------------
    def _stage(self, name: str, fn, *args, **kw):
        t0 = time.perf_counter()
        self.log(f"== stage {name} ==")
        out = fn(*args, **kw)
        self.stage_times[name] = self.stage_times.get(name, 0.0) + time.perf_counter() - t0
        return out

    # --- units -----------------------------------------------------------------------------------------------------
    def unit_path(self, unit: Unit, data_id: str) -> Path:
        from benchmark import workload

        ident = {"unit": unit.key(), "training": self.cfg["training"], "data": data_id, "code": CODE_VERSION,
                 "options": workload.predictor_options(self.cfg, unit.predictor)}
        return self.out / "units" / f"{config_mod.config_hash(ident)}.json"

    def run_units(self, units: list[Unit]) -> list[dict]:
        from benchmark import workload

        records = []
        bar = tqdm(units, desc="units", unit="unit", file=sys.stderr, dynamic_ncols=True)
        for unit in bar:
            bar.set_postfix_str(f"{unit.split[:18]} {unit.task[:8]} {unit.predictor} s{unit.seed} w{unit.window}"
                                f" x{unit.noise_scale:g}")
            data = workload.data_for(self, unit)
            path = self.unit_path(unit, data.data_id)
            if self.resume and path.exists():
                records.append(json.loads(path.read_text()))
                self.n_cached += 1
                continue
            rec = workload.run_unit(self, unit, data)
            atomic_write_json(path, rec)
            records.append(rec)
        return records

    # --- the whole run -------------------------------------------------------------------------------------------
    def run(self) -> Path:
        from benchmark import workload
        from reports.build import build

        t_start = time.perf_counter()
        started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        self.out.mkdir(parents=True, exist_ok=True)
        results: dict = {}
        self._stage("dataset", workload.prepare_dataset, self)
        if self.simulated:
            results["twin_summary"] = workload.dataset_summary(self)
        if self.cfg["excitation"]["enabled"]:
            results["excitation"] = self._stage("excitation", workload.excitation_stage, self)
        if self.cfg["identification"]["enabled"]:
            results["identification"] = self._stage("identification", workload.identification_stage, self)
        units = enumerate_units(self.cfg)
        self.log(f"{len(units)} units of work ({sum(u.group == 'main' for u in units)} for the main tables)")
        records = self._stage("predictors", self.run_units, units)
        results["records"] = records
        results["noise_floor"] = workload.noise_floors(self)
        self._stage("tables", workload.tables_stage, self, results)
        results["traces"] = self._stage("traces", workload.traces_stage, self)
        results["summary"] = workload.write_summary(self, results)
        results["run"] = {
            "profile": self.cfg["profile"], "dataset": self.cfg["dataset"], "simulated": self.simulated,
            "config": self.cfg, "config_hash": config_mod.config_hash(self.cfg), "seeds": self.cfg["seeds"],
            "window": self.cfg["window"], "filters": self.cfg["accel_filter"], "started": started,
            "machine": machine_info(), "versions": versions(), "stage_times": self.stage_times,
            "wall_s": time.perf_counter() - t_start, "units_total": len(records), "units_cached": self.n_cached,
            "units_compute_s": float(sum(r.get("fit_s", 0.0) + r.get("predict_s", 0.0) for r in records)),
        }
        atomic_write_json(self.out / "results.json", results)
        t0 = time.perf_counter()
        pdf = build(self.out)
        self.stage_times["report"] = time.perf_counter() - t0
        results["run"]["stage_times"] = self.stage_times
        results["run"]["wall_s"] = time.perf_counter() - t_start
        atomic_write_json(self.out / "results.json", results)
        pdf = build(self.out)
        self.log("\nwall time per stage:")
        for k, v in self.stage_times.items():
            self.log(f"  {k:<16} {v:8.1f} s")
        self.log(f"  {'total':<16} {results['run']['wall_s']:8.1f} s")
        self.log(f"report: {pdf}")
        return pdf


def cli_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmark run", description="Run the torquebench benchmark.")
    ap.add_argument("--profile", default="paper",
                    help=f"profile name ({', '.join(config_mod.profiles())}) or a JSON path")
    ap.add_argument("--config", default=None, help="a JSON file of overrides")
    ap.add_argument("--dataset", default=None, choices=["twin", "ur10e"], help="dataset (default: the profile's)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder (default reports/out)")
    ap.add_argument("--no-resume", action="store_true", help="recompute every unit even if cached")
    args = ap.parse_args(argv)
    overrides = list(args.set)
    if args.dataset:
        overrides.insert(0, f"dataset={args.dataset}")
    try:
        cfg = config_mod.load(args.profile, args.config, overrides)
    except config_mod.ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if cfg["dataset"] != "twin" and out == DEFAULT_OUT:
        out = DEFAULT_OUT / cfg["dataset"]
    Runner(cfg, out, resume=not args.no_resume).run()
    return 0
