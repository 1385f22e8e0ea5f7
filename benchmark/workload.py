"""The dataset-specific work of a benchmark run: data, windows, one unit, the identification stages, the tables,
the traces and the automatically written comparison. :mod:`benchmark.experiment` sequences these.

Window alignment: for every clip the evaluated targets are the samples ``W_max .. T-1`` (``W_max`` = longest window of
the run), whatever the window length of the unit, so all predictors and all window lengths are scored on the same
samples. Inverse-dynamics windows end at the target instant; forecast windows end one sample before it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from benchmark import metrics as metrics_mod
from benchmark import tables as tables_mod
from benchmark.config import ConfigError, config_hash
from benchmark.data.windows import WindowSet, make_windows
from benchmark.store import atomic_write_json

UR10E_SPLIT = "ur10e_ptp_validation"
TRAINING_KEYS = ("max_epochs", "patience", "lr", "batch_size", "max_train_windows", "epoch_windows", "lr_schedule",
                 "n_threads")


# --- dataset -------------------------------------------------------------------------------------------------------
def twin_config(cfg: dict, noise_scale: float):
    """The :class:`~benchmark.data.twin.TwinConfig` of the run (``twin.overrides`` checked against its fields)."""
    from benchmark.data.twin import TwinConfig

    over = dict(cfg["twin"]["overrides"])
    valid = {f.name for f in fields(TwinConfig)}
    bad = sorted(set(over) - valid)
    if bad:
        raise ConfigError(f"unknown config key(s) twin.overrides.{bad}; valid: {sorted(valid)}")
    for k, v in over.items():
        if isinstance(v, list):
            over[k] = tuple(v)
    return TwinConfig(seed=cfg["twin"]["seed"], noise_scale=float(noise_scale), **over)


def noise_scales(cfg: dict) -> list[float]:
    scales = [float(cfg["twin"]["noise_scale"])]
    if cfg["noise_sweep"]["enabled"] and cfg["dataset"] == "twin":
        scales += [float(s) for s in cfg["noise_sweep"]["scales"]]
    return sorted(set(scales))


def prepare_dataset(runner) -> None:
    """Load (generate or read from cache) every dataset variant the run needs; build the splits."""
    from benchmark.data.splits import paper_splits

    cfg = runner.cfg
    runner.splits = {}
    runner.data_ids = {}
    if cfg["dataset"] == "twin":
        from benchmark.data.twin import load_twin

        for s in noise_scales(cfg):
            tc = twin_config(cfg, s)
            clips = load_twin(tc)
            sp = paper_splits(clips, n_train=cfg["split_options"]["n_train"], n_test=cfg["split_options"]["n_test"],
                              by=cfg["split_options"]["val_by"])
            runner.splits[s] = {k: v for k, v in sp.items() if k in cfg["splits"]}
            runner.data_ids[s] = config_hash({"twin": tc.key(), "split": cfg["split_options"]})
            if s == float(cfg["twin"]["noise_scale"]):
                runner.twin_clips = clips
                runner.twin_cfg = tc
            runner.log(f"twin x{s:g} noise: {len(clips)} clips (SIMULATED); "
                       + "; ".join(v.describe() for v in runner.splits[s].values()))
    else:
        runner.splits[float(cfg["twin"]["noise_scale"])] = {UR10E_SPLIT: ur10e_split(cfg, runner.log)}
        runner.data_ids[float(cfg["twin"]["noise_scale"])] = config_hash({"ur10e": cfg["ur10e"]})


def ur10e_split(cfg: dict, log=print):
    """UR10e: unloaded excitation runs (train, last 20 % of each as validation) -> the ptp validation trajectory."""
    from benchmark.data.splits import Split, slice_clip
    from benchmark.data.ur10e import GAIN_SETS, default_root, load_ur10e_csv_report
    from benchmark.ur10e_identification import VALIDATION_FILE, identification_files

    root = Path(cfg["ur10e"]["root"]) if cfg["ur10e"]["root"] else default_root()
    if not root.is_dir():
        raise FileNotFoundError(f"UR10e data folder not found: {root} (see README 'Real data')")
    gains = GAIN_SETS[cfg["ur10e"]["gains"]]
    step = int(cfg["ur10e"]["decimate"])

    def load(p: Path, role: str):
        clip, report = load_ur10e_csv_report(p, repair=True, gains=gains)
        if report.dropped_rows:
            log(str(report))
        sl = slice(0, None, step)
        clip = replace(clip, t=clip.t[sl], q=clip.q[sl], qd=clip.qd[sl], current=clip.current[sl],
                       tau=clip.tau[sl], extra={k: v[sl] for k, v in clip.extra.items()},
                       meta=replace(clip.meta, role=role))
        return clip

    picked = [load(p, "train") for p in identification_files(root)]
    train, val = [], []
    for c in picked:
        cut = int(round(0.8 * len(c)))
        train.append(slice_clip(c, 0, cut, "#train"))
        val.append(slice_clip(c, cut, len(c), "#val"))
    test = [load(root / VALIDATION_FILE, "test")]
    return Split(name=UR10E_SPLIT, train=train, val=val, test=test, val_mode="block",
                 rule=f"UR10e (MEASURED): unloaded excitation runs -> ptp validation, every {step}th sample",
                 picked_train=[c.meta.name for c in picked])


def dataset_summary(runner) -> str:
    from benchmark.data.summary import twin_summary

    return twin_summary(runner.twin_clips, runner.twin_cfg)


def robot_of(cfg: dict):
    """The nominal model the classical predictors start from (the twin's truth is never given to them)."""
    if cfg["dataset"] == "twin":
        from identification.robot import cura6

        return cura6()
    from benchmark.data.ur10e import GAIN_SETS, default_root
    from identification.robot import from_urdf

    root = Path(cfg["ur10e"]["root"]) if cfg["ur10e"]["root"] else default_root()
    return from_urdf(root / "ur10e.urdf", drive_gain=GAIN_SETS[cfg["ur10e"]["gains"]], name="ur10e")


# --- windows -------------------------------------------------------------------------------------------------------
def _trimmed(clips, window: int, task: str, filt: str, w_max: int) -> WindowSet:
    """Windows of ``clips`` whose targets are samples ``w_max..T-1`` of each clip, concatenated."""
    sets = make_windows(clips, window, task, filter=filt, concat=False)
    drop = w_max - window + (0 if task == "forecast" else 1)
    parts = []
    for k, w in enumerate(sets):
        sl = slice(drop, None)
        parts.append(WindowSet(x=w.x[sl], y=w.y[sl], k_next=w.k_next[sl], task=task,
                               tau_last=None if w.tau_last is None else w.tau_last[sl],
                               clip_id=np.full(len(w.y[sl]), k, dtype=np.int32), moving=w.moving[sl]))
    x = np.concatenate([p.x for p in parts])
    x.flags.writeable = False

    def cat(name):
        return None if getattr(parts[0], name) is None else np.concatenate([getattr(p, name) for p in parts])

    return WindowSet(x=x, y=cat("y"), k_next=cat("k_next"), task=task, tau_last=cat("tau_last"),
                     clip_id=cat("clip_id"), moving=cat("moving"))


def _every_kth(ws: WindowSet, limit: int | None) -> WindowSet:
    """At most ``limit`` windows, evenly strided (validation is only for early stopping: a subset suffices)."""
    if limit is None or len(ws) <= limit:
        return ws
    k = -(-len(ws) // int(limit))
    return WindowSet(x=ws.x[::k], y=ws.y[::k], k_next=ws.k_next[::k], task=ws.task,
                     tau_last=None if ws.tau_last is None else ws.tau_last[::k],
                     clip_id=ws.clip_id[::k], moving=ws.moving[::k])


@dataclass
class UnitData:
    train: WindowSet
    val: WindowSet
    test: WindowSet
    data_id: str


def data_for(runner, unit) -> UnitData:
    """Windows for a unit (the last one is kept in memory: units are enumerated data-major)."""
    from benchmark.experiment import max_window

    key = (unit.noise_scale, unit.split, unit.task, unit.window, unit.filter)
    cache = getattr(runner, "_windows", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    runner._windows = None
    split = runner.splits[unit.noise_scale][unit.split]
    w_max = max_window(runner.cfg)
    val = _trimmed(split.val, unit.window, unit.task, unit.filter, w_max)
    data = UnitData(
        train=_trimmed(split.train, unit.window, unit.task, unit.filter, w_max),
        val=_every_kth(val, runner.cfg["training"]["max_val_windows"]),
        test=_trimmed(split.test, unit.window, unit.task, unit.filter, w_max),
        data_id=runner.data_ids[unit.noise_scale],
    )
    runner._windows = (key, data)
    return data


# --- one unit ------------------------------------------------------------------------------------------------------
def predictor_options(cfg: dict, name: str) -> dict:
    """Constructor arguments of predictor ``name`` in this run (training budget where the class takes it)."""
    from learners.registry import REGISTRY

    if name not in REGISTRY:
        raise ConfigError(f"unknown predictor {name!r} in the config; valid: {', '.join(REGISTRY)}")
    cls = REGISTRY[name][0]
    valid = set(cls._param_names())
    opts = {k: v for k, v in cfg["training"].items() if k in valid and k in TRAINING_KEYS}
    over = cfg["predictor_options"].get(name, {})
    bad = sorted(set(over) - valid)
    if bad:
        raise ConfigError(f"predictor_options.{name}: unknown option(s) {bad}; valid: {sorted(valid)}")
    opts.update(over)
    if "max_samples" in valid and "max_samples" not in opts:
        opts["max_samples"] = cfg["training"]["max_identification_samples"]
    return opts


def run_unit(runner, unit, data: UnitData) -> dict:
    """Fit on the training windows (early stopping on validation), predict the test windows, score."""
    import torch

    from learners.registry import make

    cfg = runner.cfg
    opts = predictor_options(cfg, unit.predictor)
    valid = set(type(make(unit.predictor))._param_names())
    if "seed" in valid:
        opts["seed"] = unit.seed
    if "robot" in valid:
        opts["robot"] = robot_of(cfg)
    if "progress" in valid:
        opts["progress"] = bool(cfg["training"]["progress"])
    torch.manual_seed(unit.seed)
    pred_obj = make(unit.predictor, **opts)
    t0 = time.perf_counter()
    pred_obj.fit(data.train, data.val)
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    pred = pred_obj.predict(data.test)
    predict_s = time.perf_counter() - t0
    rec = {**unit.key(), "metrics": metrics_mod.compute_all(pred, data.test.y, data.test.moving),
           "fit_s": fit_s, "predict_s": predict_s, "n_train": len(data.train), "n_val": len(data.val),
           "n_test": len(data.test), "simulated": runner.simulated}
    n_params = getattr(pred_obj, "n_parameters_", None)
    if n_params is not None:
        rec["n_parameters"] = int(n_params)
    tr = cfg["traces"]
    if (unit.group == "main" and unit.split == (tr["split"] if runner.simulated else UR10E_SPLIT)
            and unit.seed == cfg["seeds"][0] and unit.predictor in tr["predictors"]):
        sel = np.flatnonzero(data.test.clip_id == 0)[: int(tr["samples"])]
        rec["trace"] = {"pred": pred[sel].tolist(), "y": data.test.y[sel].tolist()}
    return rec


# --- excitation and identification -----------------------------------------------------------------------------------
def excitation_stage(runner) -> dict:
    """Optimise a Fourier excitation for the nominal model (CasADi + IPOPT); cached by its settings."""
    from identification.excitation import ExcitationResult, optimise_excitation

    ex = runner.cfg["excitation"]
    robot = robot_of(runner.cfg)
    path = runner.out / "excitation" / f"excitation-{config_hash({'ex': ex, 'robot': robot.name})}.json"
    if runner.resume and path.exists():
        res = ExcitationResult.load(path)
        runner.log(f"excitation: cached {path.name}")
    else:
        res = optimise_excitation(robot, harmonics=ex["harmonics"], period_s=ex["period_s"], n_grid=ex["n_grid"],
                                  starts=ex["starts"], seed=ex["seed"], criterion=ex["criterion"],
                                  max_iter=ex["max_iter"], time_limit_s=ex["time_limit_s"],
                                  n_random=ex["n_random"], rest=True, progress=runner.log)
        res.save(path)
    runner.excitation = res
    t = np.linspace(0.0, res.period_s, 400)
    q, qd, qdd = res.sample(t)
    d = res.to_dict()
    return {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(), "cond": float(d["cond"]),
            "cond_random": [float(c) for c in d.get("random_conds", [])], "cond_dense": float(d["cond_dense"]),
            "limits_dense": d.get("limits_dense"), "harmonics": ex["harmonics"],
            "criterion": ex["criterion"], "file": str(path.relative_to(runner.out))}


def identification_stage(runner) -> dict:
    """Twin: simulate the excitation run (and a loaded copy), identify OLS/WLS/LMI + friction variants, validate on
    the splits' test clips, estimate the payload. UR10e: the chain of :mod:`benchmark.ur10e_identification`."""
    if runner.cfg["dataset"] != "twin":
        return _ur10e_identification(runner)
    return _twin_identification(runner)


VARIANTS = (("OLS + viscous/Coulomb", "ols", "viscous_coulomb"), ("WLS + viscous/Coulomb", "wls", "viscous_coulomb"),
            ("LMI + viscous/Coulomb", "lmi", "viscous_coulomb"), ("LMI + cubic", "lmi", "cubic"),
            ("LMI + Stribeck", "lmi", "stribeck"))


def _twin_identification(runner) -> dict:
    from benchmark.data.preprocess import prepare
    from benchmark.data.twin import simulate_trajectory, true_plant
    from identification.payload import identify_payload

    cfg = runner.cfg
    idc = cfg["identification"]
    tc = runner.twin_cfg
    plant = true_plant(tc)
    robot = robot_of(cfg)
    exc = getattr(runner, "excitation", None)
    if exc is None:
        from identification.excitation import random_feasible_trajectory

        traj = random_feasible_trajectory(robot, harmonics=cfg["excitation"]["harmonics"], seed=0)
        sample, period = traj.sample, traj.period_s
    else:
        sample, period = exc.sample, exc.period_s
    t = np.arange(int(idc["periods"] * period * tc.rate_hz)) / tc.rate_hz
    q, qd, qdd = sample(t)
    runs = {m: prepare(simulate_trajectory(tc, plant, t, q, qd, qdd, payload_kg=m, seed=k), filter="zero_phase")
            for k, m in enumerate((0.0, float(idc["payload_kg"])))}
    run0 = runs[0.0]
    test_sets = {name: [prepare(c, filter="zero_phase") for c in sp.test]
                 for name, sp in runner.splits[float(cfg["twin"]["noise_scale"])].items()}
    lines = ["SIMULATED data (CURA6 twin). Identification on the twin's own excitation run "
             f"({idc['periods']} periods of the optimised Fourier trajectory, {len(t)} samples at {tc.rate_hz:g} Hz, "
             "no payload, zero-phase 2 Hz acceleration); validation on each split's test clips (payload unknown to "
             "the model). Error = MAE / max |tau| of the joint in the split [%]; RMS = RMSE / RMS torque [%].", ""]
    validation: dict = {}
    out_models: dict = {}
    for label, method, fric in VARIANTS:
        t0 = time.perf_counter()
        model = runner_identify(robot, run0, method, fric)
        entry = {"method": method, "friction": fric, "fit_s": time.perf_counter() - t0,
                 "train_rms": model.residual_rms.tolist(), "cond": float(model.info.get("cond_base_regressor", np.nan)),
                 "splits": {}}
        if model.theta is not None:
            entry["min_pseudo_inertia_eig"] = model.min_pseudo_inertia_eigs().tolist()
            entry["masses_kg"] = model.standard_params()[::10][: robot.n].tolist()
        all_err, all_tau = [], []
        for name, preps in test_sets.items():
            pred = np.concatenate([model.predict(p.q, p.qd, p.qdd) for p in preps])
            tau = np.concatenate([p.tau for p in preps])
            m = metrics_mod.compute(pred, tau)
            entry["splits"][name] = {"pct_max": m.pct_max, "pct_rms": m.pct_rms, "mae": m.mae}
            all_err.append(pred - tau)
            all_tau.append(tau)
        err, tau = np.concatenate(all_err), np.concatenate(all_tau)
        rmse = np.sqrt(np.mean(err**2, axis=0))
        validation[label] = {"rmse": rmse.tolist(),
                             "rel_rmse_pct": (100 * rmse / np.sqrt(np.mean(tau**2, axis=0))).tolist()}
        out_models[label] = entry
    lines.append(f"{'model':<24} {'split':<22} " + " ".join(f"{'J' + str(j + 1) + ' %max':>9}" for j in range(6)))
    for label, e in out_models.items():
        for name, s in e["splits"].items():
            lines.append(f"{label:<24} {name:<22} " + " ".join(f"{x:9.1f}" for x in s["pct_max"]))
    lines.append("")
    for label, e in out_models.items():
        extra = ""
        if "masses_kg" in e:
            extra = (f"; link masses [kg] {' '.join(f'{x:.2f}' for x in e['masses_kg'])}; "
                     f"min pseudo-inertia eig {min(e['min_pseudo_inertia_eig']):.2e}")
        lines.append(f"{label}: cond(W_b) {e['cond']:.3g}, train residual RMS [Nm] "
                     + " ".join(f"{x:.2f}" for x in e["train_rms"]) + extra)
    true_masses = [plant.robot.model.inertias[j].mass for j in range(1, robot.n + 1)]
    lines.append("true link masses [kg] (twin ground truth) " + " ".join(f"{x:.2f}" for x in true_masses))
    p_kg = float(idc["payload_kg"])
    runl = runs[p_kg]
    est = identify_payload(robot, (run0.q, run0.qd, run0.qdd, run0.tau), (runl.q, runl.qd, runl.qdd, runl.tau),
                           friction="viscous_coulomb")
    lines.append(f"payload from a loaded and an unloaded run of the same trajectory: {est.mass:.3f} +- "
                 f"{est.mass_se:.3f} kg (true {p_kg:g} kg, {100 * (est.mass / p_kg - 1):+.1f}%), com "
                 f"[{', '.join(f'{x:.3f}' for x in est.com)}] m")
    text = "\n".join(lines)
    runner.log(text)
    res = {"title": "Identification on the twin's excitation run (SIMULATED)", "text": text,
           "validation": validation, "models": out_models,
           "payload": {"mass_kg": est.mass, "mass_se_kg": est.mass_se, "true_kg": p_kg, "com_m": est.com.tolist()}}
    atomic_write_json(runner.out / "identification.json", res)
    return res


def runner_identify(robot, prep, method: str, friction: str):
    from identification.identify import identify

    return identify(robot, prep.q, prep.qd, prep.qdd, prep.tau, method=method, friction=friction)


def _ur10e_identification(runner) -> dict:
    from benchmark.ur10e_identification import format_table, run

    root = runner.cfg["ur10e"]["root"] or None
    res = run(root=Path(root) if root else None, gains=runner.cfg["ur10e"]["gains"], log=runner.log)
    res.pop("_models", None)
    validation = {k: {"rmse": v["all"]["rmse"], "rel_rmse_pct": v["all"]["rel_pct"]} for k, v in res["models"].items()}
    text = "MEASURED data (UR10e).\n" + format_table(res)
    if "payload" in res:
        text += "\n" + "\n".join(f"payload ({k} gains): {v['mass_kg']:.3f} +- {v['mass_se_kg']:.3f} kg "
                                 f"(stated 2.805 kg, {v['error_pct']:+.1f}%)" for k, v in res["payload"].items())
    out = {"title": "UR10e identification (MEASURED)", "text": text, "validation": validation}
    atomic_write_json(runner.out / "identification.json", {**out, "raw": res})
    return out


# --- tables, traces, summary ---------------------------------------------------------------------------------------
def noise_floors(runner) -> dict:
    """MAE of measured against noise-free torque on each split's evaluated test samples (twin only)."""
    if not runner.simulated:
        return {}
    from benchmark.experiment import max_window

    w_max = max_window(runner.cfg)
    out = {}
    for s, splits in runner.splits.items():
        for name, sp in splits.items():
            tau = np.concatenate([c.tau[w_max:] for c in sp.test])
            true = np.concatenate([c.extra["tau_true"][w_max:] for c in sp.test])
            out[f"{name}@{s:g}"] = metrics_mod.compute(true, tau).to_dict()
    return out


def tables_stage(runner, results: dict) -> None:
    cfg = runner.cfg
    recs = results["records"]
    main = [r for r in recs if r["group"] == "main" or (
        r["window"] == cfg["window"] and r["noise_scale"] == float(cfg["twin"]["noise_scale"]))]
    agg = tables_mod.aggregate(main)
    results["aggregate"] = agg.to_dict(orient="records")
    agg.to_csv(runner.out / "aggregate.csv", index=False)
    tabs = []
    sim = " — SIMULATED data (CURA6 twin)" if runner.simulated else " — MEASURED data (UR10e)"
    split_names = list(runner.splits[float(cfg["twin"]["noise_scale"])])
    for split in split_names:
        num, title = tables_mod.SPLIT_TABLES.get(split, ("", split))
        for task in cfg["tasks"]:
            nf = results["noise_floor"].get(f"{split}@{float(cfg['twin']['noise_scale']):g}")
            df = tables_mod.paper_table(agg, split, task, cfg["window"], float(cfg["twin"]["noise_scale"]),
                                        noise_floor=nf, with_paper=runner.simulated)
            if df.empty:
                continue
            filt = cfg["accel_filter"][task]
            caption = (f"Table {num}: {title}, {task.replace('_', ' ')} task, window {cfg['window']}, "
                       f"{filt} acceleration filter{sim}" if num else
                       f"{title}, {task.replace('_', ' ')} task, window {cfg['window']}, {filt} filter{sim}")
            stem = runner.out / "tables" / f"table_{num or split}_{task}"
            tables_mod.write_table(df, stem, caption)
            for subset in ("moving", "resting"):
                sub = tables_mod.aggregate(main, subset=subset)
                if len(sub):
                    dfs = tables_mod.paper_table(sub, split, task, cfg["window"], float(cfg["twin"]["noise_scale"]),
                                                 with_paper=False)
                    tables_mod.write_table(dfs, runner.out / "tables" / f"table_{num or split}_{task}_{subset}",
                                           caption + f" — {subset} samples only")
            tabs.append({"csv": str(stem.with_suffix(".csv").relative_to(runner.out)), "caption": caption,
                         "split": split, "task": task})
    results["tables"] = tabs
    sweeps = []
    if cfg["window_sweep"]["enabled"]:
        sweeps.append({"kind": "window_sweep", "split": cfg["window_sweep"]["split"] if runner.simulated
                       else UR10E_SPLIT, "task": cfg["window_sweep"]["task"],
                       "predictors": cfg["window_sweep"]["predictors"], "seeds": cfg["window_sweep"]["seeds"],
                       "window": cfg["window"], "noise_scale": float(cfg["twin"]["noise_scale"])})
    if cfg["noise_sweep"]["enabled"] and runner.simulated:
        sweeps.append({"kind": "noise_sweep", "split": cfg["noise_sweep"]["split"], "task": cfg["noise_sweep"]["task"],
                       "predictors": cfg["noise_sweep"]["predictors"], "seeds": cfg["noise_sweep"]["seeds"],
                       "window": cfg["window"], "noise_scale": float(cfg["twin"]["noise_scale"])})
    results["sweeps"] = sweeps
    results["comparisons"] = [{"split": s, "task": t, "predictors": cfg["traces"]["predictors"]}
                              for s in split_names for t in cfg["tasks"]]


def traces_stage(runner) -> list[dict]:
    """Predicted vs measured torque on the first test clip (first seed), from the unit records."""
    cfg = runner.cfg
    split = cfg["traces"]["split"] if runner.simulated else UR10E_SPLIT
    dt = 1.0 / runner.twin_cfg.rate_hz if runner.simulated else 0.01 * cfg["ur10e"]["decimate"]
    out = []
    for task in cfg["tasks"]:
        preds, meas = {}, None
        for p in (runner.out / "units").glob("*.json"):
            import json

            r = json.loads(p.read_text())
            if r.get("trace") and r["split"] == split and r["task"] == task and r["group"] == "main" \
                    and r["window"] == cfg["window"]:
                preds[r["predictor"]] = r["trace"]["pred"]
                meas = r["trace"]["y"]
        if meas is not None:
            out.append({"t": (np.arange(len(meas)) * dt).tolist(), "measured": meas,
                        "predictions": dict(sorted(preds.items())),
                        "title": f"{split}, {task}: first test clip, seed {cfg['seeds'][0]}"})
    return out


def _fmt_row(r) -> str:
    return f"{r['predictor']} ({r['sum_mae']:.2f} ± {r['sum_mae_std']:.2f} Nm)"


def write_summary(runner, results: dict) -> list[str]:
    """Plain statements read off the aggregate table (nothing the numbers do not show)."""
    import pandas as pd

    cfg = runner.cfg
    agg = pd.DataFrame(results.get("aggregate", []))
    label = "simulated CURA6 twin" if runner.simulated else "measured UR10e data"
    paras = [f"All figures are from the {label}; rows marked REAL CURA6 in the tables are the paper's published "
             "values on other data and are not compared on equal samples. Differences smaller than the spread over "
             "seeds are reported as ties."]
    if agg.empty:
        return paras
    for split in agg.split.unique():
        for task in cfg["tasks"]:
            sel = agg[(agg.split == split) & (agg.task == task)].sort_values("sum_mae")
            if sel.empty:
                continue
            best = sel.iloc[0]
            text = f"{split}, {task}: best {_fmt_row(best)}"
            if len(sel) > 1:
                second = sel.iloc[1]
                tie = (second.sum_mae - best.sum_mae) <= max(best.sum_mae_std, second.sum_mae_std)
                text += f"; next {_fmt_row(second)}" + (" — within the seed spread, a tie" if tie else "")
            for ref in ("persistence", "rigid_body_lmi"):
                r = sel[sel.predictor == ref]
                if len(r) and ref != best.predictor:
                    ratio = r.iloc[0].sum_mae / best.sum_mae
                    text += f"; {ref} {r.iloc[0].sum_mae:.2f} Nm ({ratio:.2f}x the best)"
            if task == "forecast":
                per = sel[sel.predictor == "persistence"]
                if len(per):
                    beat = sel[sel.sum_mae + sel.sum_mae_std < per.iloc[0].sum_mae]
                    names = [p for p in beat.predictor if p != "persistence"]
                    text += (f". Beat persistence beyond the seed spread: {', '.join(names)}" if names
                             else ". No predictor beat persistence beyond the seed spread")
                order = ["cnn_tcn_opt", "cnn_tcn", "tcn", "mc_lstm"]
                vals = {p: sel[sel.predictor == p].sum_mae.iloc[0] for p in order if (sel.predictor == p).any()}
                if len(vals) == len(order):
                    holds = all(vals[a] <= vals[b] for a, b in zip(order, order[1:]))
                    text += (". The paper's ordering CNN-TCN optimised < CNN-TCN < TCN < Mc-LSTM "
                             + ("holds here." if holds else "does not hold here: "
                                + " < ".join(sorted(vals, key=vals.get)) + "."))
            paras.append(text)
    ns = cfg["noise_sweep"]
    if ns["enabled"] and runner.simulated:
        sums: dict[str, dict[float, list[float]]] = {}
        for r in results["records"]:
            if (r["split"] == ns["split"] and r["task"] == ns["task"] and r["window"] == cfg["window"]
                    and r["seed"] in ns["seeds"] and r["predictor"] in ns["predictors"]):
                sums.setdefault(r["predictor"], {}).setdefault(r["noise_scale"], []).append(
                    r["metrics"]["all"]["sum_mae"])
        per = {s: float(np.mean(v)) for s, v in sums.get("persistence", {}).items()}
        if per:
            parts = []
            for name, by_s in sorted(sums.items()):
                if name == "persistence":
                    continue
                wins = [s for s in sorted(by_s) if s in per and np.mean(by_s[s]) < per[s]]
                parts.append(f"{name} " + (f"below persistence at noise x{', x'.join(f'{s:g}' for s in wins)}"
                                           if wins else "never below persistence"))
            paras.append(f"Noise sweep ({ns['split']}, {ns['task']}, seeds {ns['seeds']}; persistence "
                         + ", ".join(f"x{s:g}: {v:.2f} Nm" for s, v in sorted(per.items())) + "): "
                         + "; ".join(parts) + ".")
    for key, nf in results.get("noise_floor", {}).items():
        if key.endswith(f"@{float(cfg['twin']['noise_scale']):g}"):
            paras.append(f"Noise floor {key.split('@')[0]}: MAE of measured vs noise-free torque "
                         f"{nf['sum_mae']:.2f} Nm (six-joint sum); no predictor of the measured torque can be "
                         "expected far below it.")
    return paras
