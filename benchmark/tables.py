"""Tables III-V in the paper's layout, generated from result records, written as CSV, Markdown and LaTeX.

A *record* is one evaluated unit of work (see :mod:`benchmark.experiment`)::

    {"split": ..., "task": ..., "predictor": ..., "seed": int, "window": int, "noise_scale": float,
     "filter": "causal" | "zero_phase", "metrics": {"all": Metrics dict, "moving": ..., "resting": ...}, ...}

Each table has one row per predictor: MAE per joint [Nm] and its six-joint sum, the error as a % of the joint's
maximum operating torque (:mod:`benchmark.metrics` defines it) and its mean over joints, the mean MAE / RMS torque,
each as mean +- standard deviation over seeds. The noise floor (twin only) and the paper's published values (real
CURA6 data, clearly marked) are added as reference rows.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

#: Splits in table order, with the paper's table numbers and titles.
SPLIT_TABLES = {
    "low_speed_multi_load": ("III", "Low-speed, multi-load"),
    "multi_speed_low_load": ("IV", "Multi-speed, low-load"),
    "multi_speed_high_load": ("V", "Multi-speed, high-load"),
}

#: The paper's published CNN-TCN values (window 16), measured on the REAL CURA6 data, not on this benchmark's data.
#: Table III is the optimised-input CNN-TCN (its MAE sum is the 18.51 Nm of Sec. V.B). The paper states Table V's
#: sum as 22.61 Nm although its six MAE values add up to 21.62 Nm; the row below holds the values as printed.
PAPER_TABLES = {
    "low_speed_multi_load": {
        "mae": [7.58, 4.43, 4.86, 0.53, 0.55, 0.55],
        "pct": [9.4, 4.5, 4.6, 4.6, 6.9, 8.8],
        "other_sums": {"CNN-TCN normal input (paper)": 20.58, "best LSTM of ref. [14] (paper)": 22.5},
    },
    "multi_speed_low_load": {"mae": [8.12, 5.68, 6.47, 0.65, 0.577, 0.621], "pct": [7.5, 4.7, 6.3, 6.2, 7.4, 8.6]},
    "multi_speed_high_load": {"mae": [9.03, 5.38, 5.21, 0.702, 0.663, 0.63], "pct": [7.7, 4.7, 4.1, 3.9, 5.5, 8.8]},
}


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return float(np.mean(arr)), float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0


def aggregate(records: Iterable[dict], subset: str = "all") -> pd.DataFrame:
    """One row per (split, task, predictor, window, noise_scale, filter): mean and std over seeds of each metric."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        if subset not in r["metrics"]:
            continue
        key = (r["split"], r["task"], r["predictor"], r["window"], r["noise_scale"], r["filter"])
        groups[key].append(r)
    rows = []
    for key, rs in groups.items():
        ms = [r["metrics"][subset] for r in rs]
        n_j = len(ms[0]["mae"])
        row: dict = dict(zip(("split", "task", "predictor", "window", "noise_scale", "filter"), key))
        row["n_seeds"] = len(rs)
        row["n_samples"] = ms[0]["n_samples"]
        for j in range(n_j):
            row[f"mae{j + 1}"], row[f"mae{j + 1}_std"] = _mean_std([m["mae"][j] for m in ms])
            row[f"pct{j + 1}"], row[f"pct{j + 1}_std"] = _mean_std([m["pct_max"][j] for m in ms])
            row[f"max_op{j + 1}"] = ms[0]["max_op"][j]
        row["sum_mae"], row["sum_mae_std"] = _mean_std([m["sum_mae"] for m in ms])
        row["mean_pct"], row["mean_pct_std"] = _mean_std([m["mean_pct_max"] for m in ms])
        row["mean_pct_rms"], row["mean_pct_rms_std"] = _mean_std([float(np.nanmean(m["pct_rms"])) for m in ms])
        row["sum_rmse"], row["sum_rmse_std"] = _mean_std([m["sum_rmse"] for m in ms])
        rows.append(row)
    return pd.DataFrame(rows)


def _pm(mean: float, std: float, digits: int = 2) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    return f"{mean:.{digits}f}" if std == 0 else f"{mean:.{digits}f} ± {std:.{digits}f}"


def paper_table(agg: pd.DataFrame, split: str, task: str, window: int, noise_scale: float,
                noise_floor: dict | None = None, n_joints: int = 6, with_paper: bool = True) -> pd.DataFrame:
    """A display table (strings) for one split and task in the paper's layout, predictors as rows.

    Rows are sorted by the six-joint MAE sum. ``noise_floor`` (metrics dict of measured vs noise-free torque on the
    same samples) adds a reference row; ``with_paper`` adds the paper's published values (real CURA6 data).
    """
    sel = agg[(agg.split == split) & (agg.task == task) & (agg.window == window) & (agg.noise_scale == noise_scale)]
    sel = sel.sort_values("sum_mae")
    rows = []
    for _, r in sel.iterrows():
        row = {"predictor": r.predictor, "filter": r["filter"], "seeds": int(r.n_seeds)}
        for j in range(1, n_joints + 1):
            row[f"MAE J{j} [Nm]"] = _pm(r[f"mae{j}"], r[f"mae{j}_std"], 3 if j > 3 else 2)
        row["Σ MAE [Nm]"] = _pm(r.sum_mae, r.sum_mae_std)
        for j in range(1, n_joints + 1):
            row[f"Err J{j} [%]"] = _pm(r[f"pct{j}"], r[f"pct{j}_std"], 1)
        row["mean Err [%]"] = _pm(r.mean_pct, r.mean_pct_std, 1)
        row["MAE/RMS τ [%]"] = _pm(r.mean_pct_rms, r.mean_pct_rms_std, 1)
        rows.append(row)
    if noise_floor is not None:
        row = {"predictor": "noise floor (measured vs noise-free τ)", "filter": "-", "seeds": 1}
        for j in range(1, n_joints + 1):
            row[f"MAE J{j} [Nm]"] = _pm(noise_floor["mae"][j - 1], 0, 3 if j > 3 else 2)
        row["Σ MAE [Nm]"] = _pm(noise_floor["sum_mae"], 0)
        for j in range(1, n_joints + 1):
            row[f"Err J{j} [%]"] = _pm(noise_floor["pct_max"][j - 1], 0, 1)
        row["mean Err [%]"] = _pm(noise_floor["mean_pct_max"], 0, 1)
        row["MAE/RMS τ [%]"] = _pm(float(np.nanmean(noise_floor["pct_rms"])), 0, 1)
        rows.append(row)
    if with_paper and split in PAPER_TABLES and task == "forecast" and n_joints == 6:
        ref = PAPER_TABLES[split]
        label = "CNN-TCN optimised input (paper, REAL CURA6)" if split == "low_speed_multi_load" else (
            "CNN-TCN (paper, REAL CURA6)")
        row = {"predictor": label, "filter": "zero_phase", "seeds": "-"}
        for j in range(1, 7):
            row[f"MAE J{j} [Nm]"] = f"{ref['mae'][j - 1]:g}"
            row[f"Err J{j} [%]"] = f"{ref['pct'][j - 1]:g}"
        row["Σ MAE [Nm]"] = f"{sum(ref['mae']):.2f}"
        row["mean Err [%]"] = f"{np.mean(ref['pct']):.1f}"
        row["MAE/RMS τ [%]"] = "-"
        rows.append(row)
        for name, total in ref.get("other_sums", {}).items():
            rows.append({"predictor": name + ", REAL CURA6", "filter": "-", "seeds": "-", "Σ MAE [Nm]": f"{total:g}"})
    return pd.DataFrame(rows).fillna("")


def to_markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


_LATEX_ESCAPE = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "±": r"$\pm$", "Σ": r"$\Sigma$", "τ": r"$\tau$"}


def _tex(s: object) -> str:
    text = str(s)
    for a, b in _LATEX_ESCAPE.items():
        text = text.replace(a, b)
    return text


def to_latex(df: pd.DataFrame, caption: str) -> str:
    cols = list(df.columns)
    lines = [r"\begin{table}[ht]", r"\centering\scriptsize", rf"\caption{{{_tex(caption)}}}",
             r"\begin{tabular}{" + "l" * len(cols) + "}", r"\hline", " & ".join(_tex(c) for c in cols) + r" \\",
             r"\hline"]
    for _, r in df.iterrows():
        lines.append(" & ".join(_tex(r[c]) for c in cols) + r" \\")
    lines += [r"\hline", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def write_table(df: pd.DataFrame, stem: Path, caption: str) -> list[Path]:
    """Write ``stem``.csv/.md/.tex atomically; return the paths."""
    from benchmark.store import atomic_write_text

    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext, text in ((".csv", df.to_csv(index=False)), (".md", f"**{caption}**\n\n" + to_markdown(df)),
                      (".tex", to_latex(df, caption))):
        p = stem.with_suffix(ext)
        atomic_write_text(p, text)
        paths.append(p)
    return paths
