"""Figure functions of the report. Each takes plain data (from ``results.json``) and returns a matplotlib Figure
(or, for pages that continue, a list of them). The number of joints is read from the data, never assumed."""

from __future__ import annotations

import math
import textwrap
from collections import defaultdict
from functools import cache

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.font_manager import FontProperties  # noqa: E402
from matplotlib.textpath import TextToPath  # noqa: E402
from matplotlib.ticker import EngFormatter, FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from benchmark.tables import NOT_CONVERGED_MARK, record_status  # noqa: E402

SIM_NOTE = "SIMULATED data (CURA6 twin)"
A4_LANDSCAPE = (11.69, 8.27)
MEASURE_SAFETY = 0.98  # proportional text is wrapped to this fraction of the width it may take


# --- text measurement and wrapping ------------------------------------------------------------------------------
@cache
def char_em(weight: str = "normal") -> float:
    """Advance of one monospace character, in units of the font size (measured, not assumed)."""
    prop = FontProperties(family="monospace", size=10.0, weight=weight)
    width = TextToPath().get_text_width_height_descent("M" * 100, prop, ismath=False)[0]
    return width / 1000.0


def text_width(text: str, size: float, family: str = "sans-serif", weight: str = "normal") -> float:
    """Width of ``text`` set in one line at ``size`` points, in points."""
    if family == "monospace":
        return len(text) * char_em(weight) * size
    prop = FontProperties(family=family, size=size, weight=weight)
    return TextToPath().get_text_width_height_descent(text, prop, ismath=False)[0]


def chars_per_line(width_pt: float, size: float) -> int:
    """How many monospace characters at ``size`` fit in ``width_pt``."""
    return max(1, int(width_pt / (max(char_em("normal"), char_em("bold")) * size)))


def wrap_text(text: str, width_pt: float, size: float, family: str = "sans-serif", weight: str = "normal",
              subsequent_indent: str = "") -> list[str]:
    """``text`` (one paragraph) wrapped into lines no wider than ``width_pt`` at ``size`` points.

    Monospace: :func:`textwrap.wrap` to the exact number of characters; leading indentation is kept. Proportional
    fonts: wrapped to an estimate of characters, then narrowed until every line measures inside the width.
    """
    if not text.strip():
        return [""]
    if family == "monospace":
        n = chars_per_line(width_pt, size)
        return textwrap.wrap(text, n, subsequent_indent=subsequent_indent[: max(0, n // 2)],
                             break_on_hyphens=False) or [""]
    limit = width_pt * MEASURE_SAFETY
    n = max(1, int(limit / (0.45 * size)))
    while True:
        lines = textwrap.wrap(text, n, subsequent_indent=subsequent_indent, break_on_hyphens=False) or [""]
        widest = max(text_width(ln, size, family, weight) for ln in lines)
        if widest <= limit or n == 1:
            return lines
        n = max(1, min(n - 1, int(n * limit / widest)))


def fit_text(text: str, width_in: float, size: float, weight: str = "normal") -> str:
    """``text`` wrapped (lines joined by newlines) to fit ``width_in`` inches at ``size`` points."""
    return "\n".join(wrap_text(text, width_in * 72.0, size, "sans-serif", weight))


def _stamp(fig: plt.Figure, simulated: bool | str) -> None:
    """Stamp the data's origin on a figure of simulated data (``simulated``: True or the run's own label)."""
    if simulated:
        note = simulated if isinstance(simulated, str) else SIM_NOTE
        fig.text(0.99, 0.005, note, ha="right", va="bottom", fontsize=7, color="firebrick")


def _in_sweep(r: dict, sw: dict) -> bool:
    """A record belongs to a sweep by what it is (split, task, predictor, seed), not by which group ran it."""
    return (r["split"] == sw["split"] and r["task"] == sw["task"] and r["predictor"] in sw["predictors"]
            and r["seed"] in sw["seeds"])


def _sweep_figure(series: dict, xlabel: str, title: str, simulated: bool,
                  flagged: set[str] | None = None) -> plt.Figure:
    """Sum MAE (mean +- std over seeds) against the swept quantity, one line per predictor (persistence bold).

    ``flagged``: predictors with a not-converged unit in the sweep (dashed, labelled "†").
    """
    flagged = flagged or set()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, by_x in sorted(series.items()):
        xs = sorted(by_x)
        label = f"{name}{NOT_CONVERGED_MARK} (not converged)" if name in flagged else name
        ax.errorbar(xs, [np.mean(by_x[x]) for x in xs], yerr=[np.std(by_x[x]) for x in xs], marker="o", capsize=3,
                    label=label, lw=2.5 if name == "persistence" else 1.2, ls="--" if name in flagged else "-")
    if not series:
        ax.text(0.5, 0.5, "no scored units", transform=ax.transAxes, ha="center", va="center")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Σ MAE over joints [Nm]")
    ax.set_title(fit_text(title, 6.0, 12))
    ax.grid(alpha=0.3)
    if series:
        ax.legend(fontsize=7)
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def _sweep_series(records: list[dict], sw: dict, x_key: str, same_key: str) -> tuple[dict, set[str]]:
    """Σ MAE by predictor and swept value (failed units left out), and the predictors with a not-converged unit."""
    series: dict[str, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    flagged: set[str] = set()
    for r in records:
        if _in_sweep(r, sw) and r[same_key] == sw[same_key]:
            status = record_status(r)
            if status == "failed":
                continue
            if status == "not_converged":
                flagged.add(r["predictor"])
            series[r["predictor"]][r[x_key]].append(r["metrics"]["all"]["sum_mae"])
    return series, flagged


def window_sweep(records: list[dict], sw: dict, simulated: bool) -> plt.Figure:
    """Sum over joints of the MAE against window length, one line per predictor (the paper's Fig. 5)."""
    series, flagged = _sweep_series(records, sw, "window", "noise_scale")
    return _sweep_figure(series, "window length [samples]", f"Window sweep ({sw['split']}, {sw['task']})", simulated,
                         flagged)


def noise_sweep(records: list[dict], sw: dict, simulated: bool) -> plt.Figure:
    """Sum MAE against the twin's current-noise scale: where each learner overtakes persistence."""
    series, flagged = _sweep_series(records, sw, "noise_scale", "window")
    return _sweep_figure(series, "current-noise scale (x default)", f"Noise sweep ({sw['split']}, {sw['task']})",
                         simulated, flagged)


#: line colours of the size curves by family (the ``family`` recorded with each row)
SIZE_FAMILY_COLORS = {"baseline": "#555555", "classical": "#1f77b4", "semi_parametric": "#2ca02c",
                      "network": "#d62728", "structured_network": "#ff7f0e", "other": "#9467bd"}
_SIZE_STYLES = ("-", "--", ":", "-.")


def size_sweep(entry: dict, split: str, task: str, simulated: bool) -> plt.Figure:
    """Σ MAE against training samples (log-log) for one split and task: a line per predictor with its spread
    (seeds, plus folds), coloured by family, the noise floor where known, the crossovers in the legend."""
    rows = [r for r in entry.get("rows", []) if r["split"] == split and r["task"] == task
            and r["status"] != "failed" and _finite(r.get("sum_mae"))]
    cross = {c["predictor"]: c for c in entry.get("crossovers", []) if c["split"] == split and c["task"] == task}
    fig, ax = plt.subplots(figsize=(9.5, 5.2))
    by_name: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_name[r["predictor"]].append(r)
    seen: dict[str, int] = defaultdict(int)
    for name in sorted(by_name, key=lambda n: (by_name[n][0]["family"], n)):
        pts = sorted(by_name[name], key=lambda r: r["train_samples"])
        fam = pts[0]["family"]
        flagged = any(r["status"] == "not_converged" for r in pts)
        label = name + (f"{NOT_CONVERGED_MARK}" if flagged else "")
        c = cross.get(name)
        if c is not None and c.get("train_clips"):
            label += f" (beats classical from {c['train_clips']} clips)"
        ax.errorbar([r["train_samples"] for r in pts], [r["sum_mae"] for r in pts],
                    yerr=[r["spread"] if _finite(r.get("spread")) else 0.0 for r in pts], marker="o", ms=3.5,
                    capsize=2.5, lw=1.3, color=SIZE_FAMILY_COLORS.get(fam, SIZE_FAMILY_COLORS["other"]),
                    ls=_SIZE_STYLES[seen[fam] % len(_SIZE_STYLES)], label=f"{label} [{fam.replace('_', ' ')}]")
        seen[fam] += 1
    floor = entry.get("noise_floor", {}).get(split)
    if floor:
        ax.axhline(floor, color="black", lw=0.8, ls=":", label=f"noise floor {floor:.2f} Nm")
    if not rows:
        ax.text(0.5, 0.5, "no scored units", transform=ax.transAxes, ha="center", va="center")
    else:
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:,.0f}" if v >= 10 else f"{v:g}")
        for axis in (ax.xaxis, ax.yaxis):  # ticks at 1, 2, 5 x 10^k, written out
            axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(plain)
            axis.set_minor_formatter(NullFormatter())
        ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_xlabel("training samples (windows) [log]")
    ax.set_ylabel("Σ MAE over joints [Nm] [log]")
    ax.set_title(fit_text(f"Training-size sweep: {split}, {task.replace('_', ' ')} (same test samples at every "
                          "size; bars: spread over seeds and folds)", 6.0, 11))
    ax.grid(alpha=0.3, which="both")
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def size_sweep_figures(entry: dict | None, simulated: bool) -> list[plt.Figure]:
    """One :func:`size_sweep` figure per (split, task) of the sweep, in the rows' order."""
    if not entry:
        return []
    keys = list(dict.fromkeys((r["split"], r["task"]) for r in entry.get("rows", [])))
    return [size_sweep(entry, s, t, simulated) for s, t in keys]


def _n_joints_of_rows(rows: list[dict]) -> int:
    n = 0
    while any(_finite(r.get(f"mae{n + 1}")) for r in rows):
        n += 1
    return n


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(float(x))


def mae_comparison(agg_rows: list[dict], split: str, task: str, predictors: list[str], simulated: bool) -> plt.Figure:
    """Per-joint MAE bars for selected predictors (the paper's Fig. 7)."""
    rows = [r for r in agg_rows if r["split"] == split and r["task"] == task and r["predictor"] in predictors
            and r.get("status", "ok") != "failed" and _finite(r.get("mae1"))]
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(len(rows), 1)
    joints = np.arange(1, _n_joints_of_rows(rows) + 1)
    for k, r in enumerate(rows):
        mae = [r[f"mae{j}"] for j in joints]
        err = [r.get(f"mae{j}_std", 0.0) for j in joints]
        label = r["predictor"] + (f" [{r['filter']}]" if r.get("filter") and len({q.get("filter") for q in rows}) > 1
                                  else "")
        label += f"{NOT_CONVERGED_MARK} (not converged)" if r.get("status") == "not_converged" else ""
        ax.bar(joints - 0.4 + width * (k + 0.5), mae, width, yerr=err, capsize=2, label=label)
    if not rows:
        ax.text(0.5, 0.5, "no scored units", transform=ax.transAxes, ha="center", va="center")
    ax.set_xticks(joints)
    ax.set_xlabel("joint")
    ax.set_ylabel("MAE [Nm]")
    ax.set_yscale("log")
    ax.set_title(fit_text(f"Per-joint MAE ({split}, {task})", 7.0, 12))
    if rows:
        ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


def traces(trace: dict, title: str, simulated: bool) -> plt.Figure:
    """Predicted vs measured torque of one test clip, one panel per joint."""
    t = np.asarray(trace["t"])
    meas = np.asarray(trace["measured"])
    n = meas.shape[1]
    nrows = -(-n // 2)
    fig, axes = plt.subplots(nrows, 2, figsize=(10, max(4.0, 2.2 * nrows + 0.4)), sharex=True, squeeze=False)
    cells = list(axes.T.ravel())  # column-major: joints 1.. down the left column, then the right one
    for j, ax in enumerate(cells[:n]):
        ax.plot(t, meas[:, j], color="k", lw=1.2, label="measured")
        for name, pred in trace["predictions"].items():
            ax.plot(t, np.asarray(pred)[:, j], lw=0.9, label=name)
        ax.set_ylabel(f"τ{j + 1} [Nm]")
        ax.grid(alpha=0.3)
    for ax in cells[n:]:
        ax.set_visible(False)
    for col in range(2):
        visible = [ax for ax in axes[:, col] if ax.get_visible()]
        if visible:
            visible[-1].set_xlabel("t [s]")
            visible[-1].tick_params(labelbottom=True)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(fit_text(title, 9.0, 12))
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
    title = f"Optimised Fourier excitation: cond(base regressor) = {exc['cond']:.3g}{extra}"
    axes[0].set_title(fit_text(title, 6.8, 12))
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
    ax.set_title(fit_text(ident.get("title", "Identification residuals"), 7.0, 12))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    _stamp(fig, simulated)
    fig.tight_layout()
    return fig


# --- learning curves -------------------------------------------------------------------------------------------
def _finite_positive(xs: list, ys: list) -> tuple[list, list]:
    pts = [(x, y) for x, y in zip(xs, ys) if _finite(x) and _finite(y) and y > 0]
    return [p[0] for p in pts], [p[1] for p in pts]


def _curve_panel(ax: plt.Axes, title: str, units: list[dict], width_in: float) -> None:
    """One panel: training (thin) and validation (thick) loss of each unit against samples seen."""
    any_data = False
    flagged = False
    by_samples = all("samples_seen" in h for u in units for h in (u["training"].get("history") or []))
    x_key = "samples_seen" if by_samples else "epoch"
    for i, u in enumerate(units):
        tr = u["training"]
        hist = tr.get("history") or []
        status = record_status(u)
        bad = status != "ok"
        flagged |= bad
        color = f"C{i % 10}"
        ls = "--" if bad else "-"
        xs = [h.get(x_key) for h in hist]
        xv, yv = _finite_positive(xs, [h.get("val_loss") for h in hist])
        xt, yt = _finite_positive(xs, [h.get("train_loss") for h in hist])
        init = tr.get("initial_val_loss")
        if _finite(init) and init > 0:
            xv, yv = [0] + xv, [init] + yv
            ax.plot([0], [init], "o", mfc="none", color=color, ms=4)
        stop = tr.get("stop_reason", "?")
        label = f"seed {u.get('seed')}: {stop}"
        if status == "not_converged":
            label += ", NOT CONVERGED"
        elif status == "failed":
            label += ", FAILED"
        if len(hist) == 0 or (not xv and not xt):
            label += " (no finite loss)" if hist else " (no epochs)"
            ax.plot([], [], ls, color=color, label=label)
            continue
        any_data = True
        ax.plot(xv, yv, ls, color=color, lw=1.4, label=label)
        ax.plot(xt, yt, ls, color=color, lw=0.7, alpha=0.55)
        best = next((h for h in hist if h.get("epoch") == tr.get("best_epoch")), None)
        if tr.get("best_epoch") == 0 and _finite(init):  # the initialised network was the best
            best = {x_key: 0, "val_loss": init}
        if best is not None and _finite(best.get(x_key)) and _finite(best.get("val_loss")) and best["val_loss"] > 0:
            ax.plot([best[x_key]], [best["val_loss"]], marker="*", ms=10, color=color, mec="k", mew=0.5, ls="none")
    if any_data:
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no finite losses recorded", transform=ax.transAxes, ha="center", va="center", fontsize=7)
    if by_samples:
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_title(fit_text(title + (f" {NOT_CONVERGED_MARK}" if flagged else ""), width_in, 8), fontsize=8,
                 color="#9a5200" if flagged else "black")
    ax.set_xlabel("samples seen" if by_samples else "epoch", fontsize=7)
    ax.set_ylabel("loss", fontsize=7)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3, which="both", lw=0.4)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.7)


def learning_curves(groups: dict[str, list[dict]], title: str, simulated: bool,
                    per_page: int = 16) -> list[plt.Figure]:
    """Training and validation loss against samples seen (log y) of every network unit, one panel per group.

    ``groups``: panel title -> unit records with ``training``. The best epoch is starred, the loss before training
    is a ring at 0 samples, not-converged and failed units are dashed and labelled. More than ``per_page`` panels
    continue onto further pages.
    """
    names = list(groups)
    chunks = [names[i:i + per_page] for i in range(0, len(names), per_page)] or [[]]
    figs = []
    for k, chunk in enumerate(chunks):
        n = max(len(chunk), 1)
        ncols = min(4, n, max(1, math.ceil(math.sqrt(1.5 * n))))
        nrows = -(-n // ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=A4_LANDSCAPE, squeeze=False)
        for ax, name in zip(axes.ravel(), chunk):
            _curve_panel(ax, name, groups[name], 0.85 * A4_LANDSCAPE[0] / ncols)
        for ax in axes.ravel()[len(chunk):]:
            fig.delaxes(ax)
        fig.suptitle(fit_text(title + (f" (page {k + 1} of {len(chunks)})" if len(chunks) > 1 else ""), 11.0, 11),
                     fontsize=11)
        fig.text(0.01, 0.005, "thick: validation loss; thin: training loss; ★ best epoch (weights kept); "
                 "○ validation loss before training; dashed: not converged or failed.", fontsize=7,
                 ha="left", va="bottom")
        _stamp(fig, simulated)
        fig.tight_layout(rect=(0, 0.025, 1, 0.97))
        figs.append(fig)
    return figs


# --- the headline figure ---------------------------------------------------------------------------------------
def headline_figure(h, title: str, simulated: bool | str, size: tuple[float, float] = A4_LANDSCAPE,
                    top: float = 0.92, subtitle: str = "", families: dict[str, str] | None = None) -> plt.Figure:
    """Every predictor's Σ MAE per split (columns) and task (rows) as a point with its spread over seeds (or
    folds), grouped by family (colour; a gap between families). Hollow: not converged; a red cross at the right
    edge: FAILED; a star: the column's best converged predictor. Persistence (dashed) and the noise floor (dotted,
    shaded below) are reference lines. ``h``: a :class:`reports.headline.Headline`; ``families``: each name's
    family (default: :func:`reports.headline.family_of`). Steps: the rows (grouped by family), one panel per column
    (:func:`_headline_points`), the legend (:func:`_headline_legend`)."""
    from reports import headline as hl
    from reports.results import task_label

    def family_of(name: str) -> str:
        return families[name] if families is not None and name in families else hl.family_of(name)

    splits = list(dict.fromkeys(s for s, _ in h.columns))
    tasks = list(dict.fromkeys(t for _, t in h.columns))
    names_of = {t: [n for n in h.names if any((s, t) in h.points[n] for s in splits)] for t in tasks}
    fig = plt.figure(figsize=size)
    if not h.columns:
        fig.text(0.5, 0.5, "no scored units", ha="center", va="center")
        return fig
    gs = fig.add_gridspec(len(tasks), len(splits), height_ratios=[len(names_of[t]) + 2.5 for t in tasks])
    size_pt = 7.0

    def ypos(names: list[str]) -> dict[str, float]:
        out, y, last = {}, 0.0, None
        for n in names:
            fam = family_of(n)
            if last is not None and fam != last:
                y += 0.7
            out[n] = y
            y += 1.0
            last = fam
        return out

    for i, task in enumerate(tasks):
        pos = ypos(names_of[task])
        axes_row = []
        for k, split in enumerate(splits):
            ax = fig.add_subplot(gs[i, k], sharey=axes_row[0] if axes_row else None)
            axes_row.append(ax)
            _headline_points(ax, h, (split, task), pos, family_of, size_pt)
            ax.set_yticks(list(pos.values()))
            if k == 0:
                ax.set_yticklabels(list(pos), fontsize=size_pt)
                for lab, n in zip(ax.get_yticklabels(), pos):
                    lab.set_color(hl.FAMILY_COLORS[family_of(n)])
            else:
                ax.tick_params(labelleft=False)
            ax.set_ylim(max(pos.values(), default=0) + 0.8, -0.8)
            ax.tick_params(axis="x", labelsize=size_pt)
            ax.tick_params(axis="y", length=0)
            ax.grid(alpha=0.3, axis="x", which="major")
            width_in = 0.8 * size[0] / len(splits)
            parts = ([h.titles[split]] if i == 0 else []) + [task_label(task)]
            ax.set_title("\n".join(fit_text(p, width_in, 8, "bold") for p in parts), fontsize=8,
                         weight="bold" if i == 0 else "normal", loc="left")
            if i == len(tasks) - 1:
                ax.set_xlabel("Σ MAE over joints [Nm]", fontsize=size_pt)
    _headline_legend(fig, h, family_of, size_pt)
    fig.suptitle(fit_text(title, 0.95 * size[0], 11, "bold"), fontsize=11, weight="bold", y=0.985, va="top",
                 color="firebrick" if str(simulated).upper().startswith("SIMULATED") else "black")
    if subtitle:
        fig.text(0.5, 0.952, fit_text(subtitle, 0.95 * size[0], 7.5), fontsize=7.5, ha="center", va="top",
                 color="0.25")
    fig.text(0.01, 0.002, "error bars: spread over seeds (folds where the run has them); log scale where the "
             "values span more than x4; rows ordered by family, then name.", fontsize=size_pt, va="bottom")
    _stamp(fig, simulated)
    fig.tight_layout(rect=(0, 0.05, 1, top))
    return fig


def _headline_points(ax, h, col: tuple[str, str], pos: dict[str, float], family_of, size_pt: float) -> None:
    """One panel of :func:`headline_figure`: column ``col = (split, task)``'s points at rows ``pos`` (a cross and
    FAILED for a failed one), the persistence and noise-floor lines, and the x axis (log where the values span
    more than x4)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    from reports import headline as hl

    split = col[0]
    pts = {n: p for n, p in h.column(col).items() if n in pos}
    finite = [p.mean for p in pts.values() if math.isfinite(p.mean)]
    refs = [v for v in (h.noise_floor.get(split),) if v is not None]
    if "persistence" in pts and math.isfinite(pts["persistence"].mean):
        refs.append(pts["persistence"].mean)
    vals = finite + refs
    if not vals:
        ax.text(0.5, 0.5, "no scored units", transform=ax.transAxes, ha="center", va="center",
                fontsize=size_pt)
    lo = min(vals) if vals else 1.0
    hi = max([p.mean + p.spread for p in pts.values() if math.isfinite(p.mean)] + vals) if vals else 2.0
    log = lo > 0 and hi / lo > 4.0
    for n, p in pts.items():
        color = hl.FAMILY_COLORS[family_of(n)]
        y = pos[n]
        if p.status == "failed" or not math.isfinite(p.mean):
            ax.plot([1.0], [y], marker="x", color="firebrick", ms=6, mew=1.6, ls="none",
                    transform=ax.get_yaxis_transform(), clip_on=False)
            ax.text(0.985, y, "FAILED", color="firebrick", fontsize=size_pt, ha="right", va="center",
                    weight="bold", transform=ax.get_yaxis_transform())
            continue
        hollow = p.status == "not_converged"
        ax.errorbar([p.mean], [y], xerr=[[min(p.spread, p.mean * 0.999) if log else p.spread],
                                        [p.spread]], color=color, lw=1.0, capsize=2, ls="none")
        ax.plot([p.mean], [y], marker="*" if p.best else "o", ms=10 if p.best else 5, color=color,
                mfc="white" if hollow else color, mec="k" if p.best else color, mew=0.8 if p.best else 1.2,
                ls="none", zorder=3)
    if "persistence" in pts and math.isfinite(pts["persistence"].mean):
        ax.axvline(pts["persistence"].mean, color="firebrick", ls="--", lw=0.9, zorder=1)
    floor = h.noise_floor.get(split)
    if floor is not None:
        ax.axvline(floor, color="0.4", ls=":", lw=1.0, zorder=1)
        ax.axvspan(lo * 0.5 if log else 0.0, floor, color="0.9", zorder=0)
    if log:
        ax.set_xscale("log")
        ax.set_xlim(lo / 1.15, hi * 1.15)
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    elif vals:
        pad = max(0.05 * (hi - lo), 0.02 * max(abs(hi), 1e-9))
        ax.set_xlim(lo - pad, hi + pad)


def _headline_legend(fig, h, family_of, size_pt: float) -> None:
    """The legend of :func:`headline_figure` (the families present, the markers, the reference lines)."""
    from matplotlib.lines import Line2D

    from reports import headline as hl

    handles = [Line2D([], [], marker="o", color=c, ls="none", label=f) for f, c in hl.FAMILY_COLORS.items()
               if any(family_of(n) == f for n in h.names)]
    handles += [Line2D([], [], marker="o", color="0.3", mfc="white", ls="none", label="not converged (hollow)"),
                Line2D([], [], marker="*", color="0.3", mec="k", ms=9, ls="none", label="best converged"),
                Line2D([], [], marker="x", color="firebrick", ls="none", label="FAILED"),
                Line2D([], [], color="firebrick", ls="--", label="persistence"),
                Line2D([], [], color="0.4", ls=":", label="noise floor")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=size_pt, frameon=False,
               bbox_to_anchor=(0.5, 0.012))
