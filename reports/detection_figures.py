"""Figures of the collision-detection stage (:mod:`benchmark.stages.detection`), drawn from ``results["detection"]``.

:func:`pages` draws them into an open ``PdfPages``; :func:`iter_figures` yields them (for a builder that checks or
numbers its pages); :func:`figure_specs` lists them as functions and the data each draws (for a figure cache).
Pages:

* per split and task: the ROC (detection rate against the false alarms per hour *measured* on the contact-free test
  samples, one curve per predictor, the momentum observer and the noise-free oracle as references) beside the trap
  plot (sum MAE against detection at matched measured false alarms: a low MAE does not make a detector);
* per task, on the first split: residual traces around three injected contacts (a push in motion, one at rest, an
  impulse) for the best predictors, persistence (forecast task), the observer and the oracle, with the thresholds;
* with real contact recordings (``results["detection"]["contact_recordings"]``): the labelled episodes on the
  residual of the dataset's identified model (onset jitter shown), and the detections of the observer.

Every figure carries the dataset label of the run (SIMULATED or MEASURED). The detector's settings (the alarm-time
limit of the ROC points) are read from what the run wrote (``results["detection"]["detector"]``), never from the
detection code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reports.figures import fit_text  # noqa: E402

OBSERVER = "momentum observer"
ORACLE = "oracle (noise-free torque)"
A4_LANDSCAPE = (11.69, 8.27)


def _label(fig: plt.Figure, label: str) -> None:
    colour = "firebrick" if label.upper().startswith("SIMULATED") else "navy"
    fig.text(0.99, 0.005, label, ha="right", va="bottom", fontsize=7, color=colour)


def _style(name: str) -> dict:
    if name == OBSERVER:
        return {"color": "k", "lw": 2.4, "ls": "-", "zorder": 5}
    if name == ORACLE:
        return {"color": "0.5", "lw": 1.6, "ls": "--", "zorder": 4}
    if name == "persistence":
        return {"color": "firebrick", "lw": 2.0, "ls": "-", "zorder": 4}
    return {"lw": 1.1, "ls": "-"}


def _num(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return float("nan")
    return v


def roc_figure(split: str, task: str, td: dict, sd: dict, det: dict) -> plt.Figure:
    """ROC and the MAE-vs-detection plot of one split and task; ROC points with the alarm on for more than the
    run's ``detector.max_alarm_time_pct`` of the time are left out (all kept where the run wrote none)."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11.0, 4.8), gridspec_kw={"width_ratios": [1.35, 1.0]})
    target = float(det.get("false_alarms_per_h", 1.0))
    max_on = (det.get("detector") or {}).get("max_alarm_time_pct")
    max_on = float("inf") if max_on is None else float(max_on)
    matched = float(sd.get("matched_rate_per_h", target))
    for name, roc in sorted(td["roc"].items(), key=lambda kv: (kv[0] in (OBSERVER, ORACLE), kv[0])):
        fa = np.array([_num(v) for v in roc["false_alarms_per_h"]])
        dr = np.array([_num(v) for v in roc["detection_pct"]])
        on = np.array([_num(v) for v in roc.get("alarm_time_pct", [0.0] * len(fa))])
        ok = np.isfinite(fa) & np.isfinite(dr) & (on <= max_on)
        order = np.argsort(fa[ok], kind="stable")
        x, y = fa[ok][order], np.maximum.accumulate(dr[ok][order])  # best detection at <= x measured alarms/h
        line = ax.step(x, y, where="post", label=name, **_style(name))[0]
        ax.plot(fa[ok], dr[ok], ls="none", marker=".", ms=3, color=line.get_color(), alpha=0.6)
    ax.set_xscale("symlog", linthresh=max(matched, 1e-3))
    ax.axvline(target, color="tab:green", ls=":", lw=1, label=f"target {target:g}/h")
    if matched > target:
        ax.axvline(matched, color="tab:olive", ls=":", lw=1, label=f"1 alarm in test ({matched:.3g}/h)")
    ax.set_xlabel("false alarms per hour, measured on contact-free test samples", fontsize=8)
    if math.isfinite(max_on):
        fig.text(0.01, 0.005, f"ROC points with the alarm on for more than {max_on:g} % of the contact-free "
                 "time are left out (merged events undercount there).", fontsize=7, va="bottom")
    ax.set_ylabel(fit_text("contacts detected [%] (best at ≤ x; dots: sweep points)", 3.0, 9), fontsize=9)
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    ax.set_title(fit_text(f"ROC: {split}, {task.replace('_', ' ')}", 6.0, 10), fontsize=10)
    key = next((k for r in td["rows"] for k in r if k.startswith("detected @")), None)
    xs, ys, names = [], [], []
    for r in td["rows"]:
        mae = _num(r.get("sum MAE [Nm]"))
        d = _num(r.get(key)) if key else float("nan")
        if np.isfinite(mae) and np.isfinite(d):
            xs.append(mae)
            ys.append(d)
            names.append(r["detector"])
    for x, y, nm in zip(xs, ys, names):
        ax2.scatter([x], [y], s=30 if nm != "persistence" else 60,
                    color="firebrick" if nm == "persistence" else "tab:blue", zorder=3)
        ax2.annotate(nm, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    for r in td["rows"]:
        if r["detector"] in (OBSERVER, ORACLE) and key and np.isfinite(_num(r.get(key))):
            ax2.axhline(_num(r[key]), **{**_style(r["detector"]), "lw": 1.0})
            ax2.text(0.01, _num(r[key]), r["detector"], fontsize=7, transform=ax2.get_yaxis_transform(),
                     va="bottom")
    ax2.set_xlabel("Σ MAE over joints on the contact-free test set [Nm]")
    ax2.set_ylabel(fit_text(f"detected @ ≤ {matched:.3g} false alarms/h measured [%]", 3.0, 8), fontsize=8)
    ax2.set_ylim(-2, 102)
    ax2.grid(alpha=0.3)
    ax2.set_title(fit_text("MAE against detection (the forecast trap)", 4.5, 10), fontsize=10)
    if not xs:
        ax2.text(0.5, 0.5, "no scored predictor", transform=ax2.transAxes, ha="center", va="center")
    _label(fig, det.get("label", ""))
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def _pick_trace_rows(td: dict, task: str, limit: int = 4) -> list[str]:
    key = next((k for r in td["rows"] for k in r if k.startswith("detected @")), None)
    preds = [r for r in td["rows"] if r["detector"] not in (OBSERVER, ORACLE) and r["detector"] in td["traces"]]
    preds.sort(key=lambda r: -_num(r.get(key)) if key and np.isfinite(_num(r.get(key))) else 1.0)
    names = [r["detector"] for r in preds]
    out = []
    if "persistence" in names:
        out.append("persistence")
    for nm in names:
        if len(out) >= limit - 2:
            break
        if nm not in out:
            out.append(nm)
    for ref in (OBSERVER, ORACLE):
        if ref in td["traces"]:
            out.append(ref)
    return out[:limit]


def traces_figure(split: str, task: str, td: dict, det: dict) -> plt.Figure | None:
    """Residuals on the contact's joint around the trace contacts, with the thresholds."""
    rows = _pick_trace_rows(td, task)
    if not rows:
        return None
    ncol = max(len(td["traces"][n]) for n in rows)
    if ncol == 0:
        return None
    fig, axes = plt.subplots(len(rows), ncol, figsize=(11.0, 1.9 * len(rows) + 0.9), squeeze=False,
                             sharex="col")
    for i, name in enumerate(rows):
        for k in range(ncol):
            ax = axes[i, k]
            trs = td["traces"][name]
            if k >= len(trs):
                ax.set_visible(False)
                continue
            tr = trs[k]
            t = np.asarray(tr["t_s"], float)
            r = np.array([_num(v) for v in tr["r"]])
            ext = np.asarray(tr["tau_ext"], float)
            c, m = float(tr["threshold_nm"]), float(tr["center_nm"])
            ax.fill_between(t, 0.0, ext, color="0.85", step="mid", label="injected τ_ext")
            ax.plot(t, r - m, color="tab:blue", lw=1.1, label="residual − centre")
            ax.axhline(c, color="tab:red", ls="--", lw=0.9, label="threshold")
            ax.axhline(-c, color="tab:red", ls="--", lw=0.9)
            ax.axvspan(0.0, float(tr["duration_s"]), color="gold", alpha=0.15)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if i == 0:
                ax.set_title(fit_text(f"{tr['kind']} on J{tr['joint'] + 1}, {tr['phase']}, "
                                      f"{tr['torque_nm']:+.1f} Nm", 3.3, 8), fontsize=8)
            if k == 0:
                ax.set_ylabel(fit_text(name, 1.3, 7) + "\n[Nm]", fontsize=7)
            if i == len(rows) - 1:
                ax.set_xlabel("t from contact onset [s]", fontsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(fit_text(f"Residuals around injected contacts: {split}, {task.replace('_', ' ')} (thresholds for "
                          f"{det.get('false_alarms_per_h', 1):g} false alarm/h set on validation)", 10.0, 10),
                 fontsize=10)
    _label(fig, det.get("label", ""))
    fig.tight_layout(rect=(0, 0.02, 1, 0.96))
    return fig


def pushes_figure(ur: dict) -> plt.Figure | None:
    """The residual of every real contact recording (``results["detection"]["contact_recordings"]``) with the
    labelled episodes and the observer's detections."""
    labels = ur.get("labels") or {}
    traces = labels.get("traces") or {}
    if not traces:
        return None
    files = sorted(traces)
    fig, axes = plt.subplots(len(files), 1, figsize=(11.0, 2.8 * len(files) + 0.8), squeeze=False)
    obs = None
    for res in (ur.get("results") or {}).values():
        if isinstance(res, dict) and "observer" in res and isinstance(res["observer"], dict) \
                and "per_episode" in res["observer"]:
            obs = res["observer"]
            break
    if obs is None:
        st = (ur.get("results") or {}).get("standalone_observer")
        if isinstance(st, dict) and "per_episode" in st:
            obs = st
    eps = labels.get("episodes", [])
    for ax, f in zip(axes[:, 0], files):
        d = traces[f]
        t = np.asarray(d["t"], float)
        r = np.asarray(d["r"], float)
        for j in range(r.shape[1]):
            ax.plot(t, r[:, j] - np.median(r[:, j]), lw=0.8, label=f"J{j + 1}")
        for e in (e for e in eps if e["file"] == f):
            ax.axvspan(e["onset_s"], e["end_s"], color="gold", alpha=0.25)
            ax.errorbar([e["onset_s"]], [0.0], xerr=[[0.0], [e["onset_jitter_s"]]], color="k", capsize=2, lw=0.8)
        if obs is not None:
            for p in obs["per_episode"]:
                if p["file"] == f and p["detected"]:
                    ax.axvline(p["onset_s"] + _num(p["delay_ms"]) / 1000.0, color="k", lw=1.2, ls="-.")
        ax.set_title(fit_text(f"{f}: residual − median [Nm] (labelled episodes shaded, onset jitter bar; observer "
                              "detections dash-dot)", 10.0, 9), fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, ncol=6, loc="upper right")
    n = len(eps)
    jit = [e["onset_jitter_s"] for e in eps]
    txt = (f"{n} labelled episodes; onset jitter over {labels.get('n_variants', '?')} detector settings: median "
           f"{1000 * float(np.median(jit)) if jit else float('nan'):.0f} ms, max "
           f"{1000 * float(np.max(jit)) if jit else float('nan'):.0f} ms. Labeller: {labels.get('method', '')}.")
    fig.text(0.01, 0.005, fit_text(txt, 8.5, 7), fontsize=7, va="bottom")
    _label(fig, ur.get("label", ""))
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def _pick(d: dict, keys: tuple[str, ...]) -> dict:
    return {k: d[k] for k in keys if k in d}


def figure_specs(results: dict) -> list[tuple[str, Callable[..., plt.Figure | None], tuple]]:
    """``(name, function, arguments)`` of every detection figure of ``results`` (``results["detection"]``, or
    ``results`` itself when it is that), in page order; each function is given only the data it draws (a figure
    cache hashes them). A function may return None (nothing to draw)."""
    det = results.get("detection", results if "splits" in results else None)
    if not det:
        return []
    meta = _pick(det, ("false_alarms_per_h", "label", "detector"))
    specs: list[tuple[str, Callable[..., plt.Figure | None], tuple]] = []
    splits = det.get("splits", {})
    for split, sd in splits.items():
        for task, td in sd.get("tasks", {}).items():
            if td.get("roc"):
                specs.append((f"ROC {split} {task}", roc_figure,
                              (split, task, _pick(td, ("roc", "rows")), _pick(sd, ("matched_rate_per_h",)), meta)))
    if splits:
        split, sd = next(iter(splits.items()))
        for task, td in sd.get("tasks", {}).items():
            specs.append((f"detection traces {split} {task}", traces_figure,
                          (split, task, _pick(td, ("rows", "traces")), meta)))
    if det.get("contact_recordings"):
        specs.append(("contact recordings", pushes_figure, (det["contact_recordings"],)))
    return specs


def iter_figures(results: dict) -> Iterator[plt.Figure]:
    """Every detection figure of ``results`` (``results["detection"]``, or ``results`` itself when it is that)."""
    for _name, fn, args in figure_specs(results):
        fig = fn(*args)
        if fig is not None:
            yield fig


def pages(pdf, results: dict) -> int:
    """Draw the detection pages into the open ``PdfPages`` ``pdf``; returns how many were drawn."""
    n = 0
    for fig in iter_figures(results):
        pdf.savefig(fig)
        plt.close(fig)
        n += 1
    return n
