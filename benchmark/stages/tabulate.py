"""Noise floors, the paper's tables (one per split and task, every predictor a row), the traces."""

from __future__ import annotations

import shutil

import numpy as np

from benchmark import metrics as metrics_mod
from benchmark import tables as tables_mod
from benchmark.data.windows import INFORMATION, is_forecast
from benchmark.stages.windows import max_window


def noise_floors(runner) -> dict:
    """MAE of measured against noise-free torque on each split's evaluated test samples (where the dataset knows
    the noise-free torque, i.e. a simulator)."""
    w_max = max_window(runner.cfg)
    out = {}
    for s, splits in runner.splits.items():
        for name, sp in splits.items():
            true = [runner.dataset.noise_free_torque(c) for c in sp.test]
            if any(t is None for t in true):
                continue
            tau = np.concatenate([c.tau[w_max:] for c in sp.test])
            out[f"{name}@{s:g}"] = metrics_mod.compute(np.concatenate([t[w_max:] for t in true]), tau).to_dict()
    return out


def main_records(runner, records: list[dict]) -> list[dict]:
    """The records of the main tables: main units, and any unit at the main window and noise scale."""
    cfg = runner.cfg
    s0 = float(cfg["twin"]["noise_scale"])
    return [r for r in records if r["group"] == "main" or (r["window"] == cfg["window"] and r["noise_scale"] == s0)]


def tables_stage(runner, results: dict) -> None:
    cfg = runner.cfg
    tdir = runner.out / "tables"
    if tdir.exists():  # tables of an earlier run (maybe another configuration) never stand beside this run's
        shutil.rmtree(tdir)
    main = main_records(runner, results["records"])
    agg = tables_mod.aggregate(main)
    results["aggregate"] = agg.to_dict(orient="records")
    agg.to_csv(runner.out / "aggregate.csv", index=False)
    tabs = []
    label = runner.dataset.label
    s0 = float(cfg["twin"]["noise_scale"])
    split_names = list(runner.splits[s0])
    for split in split_names:
        num, title = runner.dataset.split_title(split)
        for task in cfg["tasks"]:
            nf = results["noise_floor"].get(f"{split}@{s0:g}")
            filt = cfg["accel_filter"][task]
            df = tables_mod.paper_table(agg, split, task, cfg["window"], s0, noise_floor=nf,
                                        with_paper=runner.dataset.paper_reference and task == "forecast",
                                        default_filter=filt)
            if df.empty:
                continue
            what = (f"{title}, {task.replace('_', ' ')} task ({INFORMATION[task]}), window {cfg['window']}, "
                    f"{filt} acceleration filter (rows marked [zero-phase] use the paper's look-ahead filter and "
                    "are not ranked)")
            caption = (f"Table {num}: " if num else "") + what + f" — {label}"
            stem = tdir / f"table_{num or split}_{task}"
            tables_mod.write_table(df, stem, caption)
            for subset in ("moving", "resting"):
                sub = tables_mod.aggregate(main, subset=subset)
                if len(sub):
                    dfs = tables_mod.paper_table(sub, split, task, cfg["window"], s0, with_paper=False,
                                                 default_filter=filt)
                    tables_mod.write_table(dfs, tdir / f"table_{num or split}_{task}_{subset}",
                                           caption + f" — {subset} samples only")
            tabs.append({"csv": str(stem.with_suffix(".csv").relative_to(runner.out)), "caption": caption,
                         "split": split, "task": task, "information": INFORMATION[task]})
    results["tables"] = tabs
    sweeps = []
    default = runner.dataset.default_split(cfg)
    for kind in ("window_sweep", "noise_sweep"):
        sw = cfg[kind]
        if not sw["enabled"] or (kind == "noise_sweep" and len(runner.dataset.variants(cfg)) < 2):
            continue
        sweeps.append({"kind": kind, "split": sw["split"] if sw["split"] in split_names else default,
                       "task": sw["task"], "predictors": sw["predictors"], "seeds": sw["seeds"],
                       "window": cfg["window"], "noise_scale": s0})
    results["sweeps"] = sweeps
    results["comparisons"] = [{"split": s, "task": t, "predictors": cfg["traces"]["predictors"]}
                              for s in split_names for t in cfg["tasks"]]


def traces_stage(runner, records: list[dict]) -> list[dict]:
    """Predicted vs measured torque on the first test clip (first seed), from this run's unit records only."""
    cfg = runner.cfg
    dt = 1.0 / runner.dataset.rate_hz(cfg)
    out = []
    for task in cfg["tasks"]:
        preds, meas = {}, None
        for r in records:
            if r.get("trace") and r["split"] == runner.trace_split and r["task"] == task and r["group"] == "main" \
                    and r["window"] == cfg["window"]:
                preds[r["predictor"]] = r["trace"]["pred"]
                meas = r["trace"]["y"]
        if meas is not None:
            out.append({"t": (np.arange(len(meas)) * dt).tolist(), "measured": meas,
                        "predictions": dict(sorted(preds.items())), "forecast": is_forecast(task),
                        "title": f"{runner.trace_split}, {task}: first test clip, seed {cfg['seeds'][0]}"})
    return out
