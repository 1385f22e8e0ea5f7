"""Figure functions of the report. Each takes plain data (from ``results.json``) and returns a matplotlib Figure."""

from __future__ import annotations

from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

SIM_NOTE = "SIMULATED data (CURA6 twin)"


def _stamp(fig, simulated: bool) -> None:
    if simulated:
        fig.text(0.99, 0.005, SIM_NOTE, ha="right", va="bottom", fontsize=7, color="firebrick")


def _in_sweep(r: dict, sw: dict) -> bool:
    """A record belongs to a sweep by what it is (split, task, predictor, seed), not by which group ran it."""
    return (r["split"] == sw["split"] and r["task"] == sw["task"] and r["predictor"] in sw["predictors"]
            and r["seed"] in sw["seeds"])


def _sweep_figure(series: dict, xlabel: str, title: str, simulated: bool) -> plt.Figure:
    """Sum MAE (mean +- std over seeds) against the swept quantity, one line per predictor (persistence bold)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, by_x in sorted(series.items()):
        xs = sorted(by_x)
        ax.errorbar(xs, [np.mean(by_x[x]) for x in xs], yerr=[np.std(by_x[x]) for x in xs], marker="o", capsize=3,
                    label=name, lw=2.5 if name == "persistence" else 1.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("sum of six-joint MAE [Nm]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def window_sweep(records: list[dict], sw: dict, simulated: bool) -> plt.Figure:
    """Sum of six-joint MAE against window length, one line per predictor (the paper's Fig. 5)."""
    series: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if _in_sweep(r, sw) and r["noise_scale"] == sw["noise_scale"]:
            series[r["predictor"]][r["window"]].append(r["metrics"]["all"]["sum_mae"])
    return _sweep_figure(series, "window length [samples]", f"Window sweep ({sw['split']}, {sw['task']})", simulated)


def noise_sweep(records: list[dict], sw: dict, simulated: bool) -> plt.Figure:
    """Sum MAE against the twin's current-noise scale: where each learner overtakes persistence."""
    series: dict[str, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if _in_sweep(r, sw) and r["window"] == sw["window"]:
            series[r["predictor"]][r["noise_scale"]].append(r["metrics"]["all"]["sum_mae"])
    return _sweep_figure(series, "current-noise scale (x default)", f"Noise sweep ({sw['split']}, {sw['task']})",
                         simulated)


def mae_comparison(agg_rows: list[dict], split: str, task: str, predictors: list[str], simulated: bool) -> plt.Figure:
    """Per-joint MAE bars for selected predictors (the paper's Fig. 7)."""
    rows = [r for r in agg_rows if r["split"] == split and r["task"] == task and r["predictor"] in predictors]
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(len(rows), 1)
    joints = np.arange(1, 7)
    for k, r in enumerate(rows):
        mae = [r[f"mae{j}"] for j in joints]
        err = [r[f"mae{j}_std"] for j in joints]
        ax.bar(joints - 0.4 + width * (k + 0.5), mae, width, yerr=err, capsize=2, label=r["predictor"])
    ax.set_xticks(joints)
    ax.set_xlabel("joint")
    ax.set_ylabel("MAE [Nm]")
    ax.set_yscale("log")
    ax.set_title(f"Per-joint MAE ({split}, {task})")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def traces(trace: dict, title: str, simulated: bool) -> plt.Figure:
    """Predicted vs measured torque of one test clip, one panel per joint."""
    t = np.asarray(trace["t"])
    meas = np.asarray(trace["measured"])
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        ax.plot(t, meas[:, j], color="k", lw=1.2, label="measured")
        for name, pred in trace["predictions"].items():
            ax.plot(t, np.asarray(pred)[:, j], lw=0.9, label=name)
        ax.set_ylabel(f"τ{j + 1} [Nm]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(title)
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def excitation(exc: dict) -> plt.Figure:
    """The optimised excitation trajectory (q, qd, qdd) with its condition number."""
    t = np.asarray(exc["t"])
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, key, unit in zip(axes, ("q", "qd", "qdd"), ("rad", "rad/s", "rad/s²")):
        ax.plot(t, np.asarray(exc[key]))
        ax.set_ylabel(f"{key} [{unit}]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    rnd = exc.get("cond_random") or []
    extra = f"; random feasible: median {np.median(rnd):.3g}" if rnd else ""
    axes[0].set_title(f"Optimised Fourier excitation: cond(base regressor) = {exc['cond']:.3g}{extra}")
    fig.tight_layout()
    return fig


def identification_residuals(ident: dict, simulated: bool) -> plt.Figure:
    """Per-joint validation RMSE of each identified model, relative to the joint's RMS torque."""
    methods = ident["validation"]
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(len(methods), 1)
    joints = np.arange(1, len(next(iter(methods.values()))["rel_rmse_pct"]) + 1)
    for k, (name, m) in enumerate(methods.items()):
        ax.bar(joints - 0.4 + width * (k + 0.5), m["rel_rmse_pct"], width, label=name)
    ax.set_xticks(joints)
    ax.set_xlabel("joint")
    ax.set_ylabel("validation RMSE / RMS torque [%]")
    ax.set_title(ident.get("title", "Identification residuals"))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig
