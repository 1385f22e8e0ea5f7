"""Tables III-V in the paper's layout, generated from result records, written as CSV, Markdown and LaTeX.

A *record* is one evaluated unit of work (see :mod:`benchmark.experiment`)::

    {"split": ..., "task": "forecast" | "forecast_planned" | "inverse_dynamics", "predictor": ..., "seed": int,
     "window": int, "noise_scale": float, "filter": "causal" | "zero_phase",
     "status": "ok" | "not_converged" | "failed", "failure": reason (failed only),
     "metrics": {"all": Metrics dict, "moving": ..., "resting": ...} (absent when failed),
     "training": {"history": [...], "best_epoch": int, "stop_reason": str, "converged": bool, ...} (networks)}

A record without ``status`` is an old one: "ok" (or "failed" when it has no metrics, "not_converged" when its
training says so). The number of joints is read from the metrics' per-joint lists, never assumed.

Each table has one row per predictor (and filter): the metrics of :data:`METRICS` (MAE per joint [Nm] and its sum
over joints, the error as a % of the joint's maximum operating torque, as defined in :mod:`benchmark.metrics`, and
its mean over joints, the mean MAE / RMS torque), each as mean +- standard deviation over seeds; the row's status
over seeds; the best epoch and samples seen of networks. Only converged rows are ranked: a not-converged row is
marked with :data:`NOT_CONVERGED_MARK` and a footnote, a failed row reads FAILED with its reason, never a number.
The noise floor (twin only) and the paper's published values (real CURA6 data, clearly marked) are reference rows.
A row whose acceleration filter differs from the table's default is labelled, e.g. ``tcn [zero-phase]``.

**Test parts and folds.** A record scored in test parts (``test_parts``: part -> Metrics dicts) stands for one record
per part, the part's name as its split (:func:`expand_parts`). Splits that are folds of one rotation
(``<base>~fold<i>``, :mod:`benchmark.data.splits`) are pooled by :func:`fold_aggregate`: the mean over folds of the
per-fold means, the seed spread (the mean over folds of the per-fold std over seeds, ``_std``) and the fold spread
(the std over folds of the per-fold means, ``_fold_std``), which the display shows as ``mean ± seed std
[folds ± fold std]``.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.data.splits import SETS

#: Splits in table order, with the paper's table numbers and titles (from their one place, ``splits.SETS``).
SPLIT_TABLES = {name: (s.table, s.title) for name, s in SETS.items()}

#: Tasks in table order with their display names.
TASK_LABELS = {
    "forecast": "forecast",
    "forecast_planned": "forecast (planned q, qd, qdd at t+1)",
    "inverse_dynamics": "inverse dynamics",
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

STATUSES = ("ok", "not_converged", "failed")
#: How a row's status reads in a table.
STATUS_LABELS = {"ok": "ok", "not_converged": "not converged", "failed": "FAILED"}
NOT_CONVERGED_MARK = "†"
FAILED_TEXT = "FAILED"
#: Display names of the acceleration filters (the label of a row whose filter is not the table's default).
FILTER_LABELS = {"causal": "causal", "zero_phase": "zero-phase"}
#: The fields that identify an aggregated row (one row per combination, seeds pooled).
KEY_FIELDS = ("split", "task", "predictor", "window", "noise_scale", "filter")


@dataclass(frozen=True)
class MetricSpec:
    """One metric of the tables: how to read it from a Metrics dict and how to show it.

    ``aggregate`` writes column ``name`` (scalar) or ``name1 .. nameN`` (per joint), each with ``_std`` beside it
    when ``spread`` (mean +- std over seeds; otherwise the first seed's value, for quantities equal over seeds).
    """

    source: Callable[[dict], float | Sequence[float]]  #: value(s) from one record's Metrics dict
    label: str  #: column header; per-joint labels hold ``{j}`` (joint number, from 1)
    per_joint: bool = False
    digits: int | None = None  #: decimals; None: 2 when every value of the column is >= 1, else 3
    spread: bool = True
    show: bool = True  #: a column of :func:`paper_table`
    lower_is_better: bool = True
    paper: Callable[[dict], float | Sequence[float]] | None = None  #: value(s) from a PAPER_TABLES entry

    def columns(self, name: str, n_joints: int) -> list[str]:
        """The aggregate columns of this metric (means; ``+ "_std"`` for the spreads)."""
        return [f"{name}{j}" for j in range(1, n_joints + 1)] if self.per_joint else [name]

    def headers(self, n_joints: int) -> list[str]:
        """The display headers, in the order of :meth:`columns`."""
        return [self.label.format(j=j) for j in range(1, n_joints + 1)] if self.per_joint else [self.label]


#: The metric registry: every table column family, in display order. A new metric is one entry here.
METRICS: dict[str, MetricSpec] = {
    "mae": MetricSpec(lambda m: m["mae"], "MAE J{j} [Nm]", per_joint=True, paper=lambda ref: ref["mae"]),
    "sum_mae": MetricSpec(lambda m: m["sum_mae"], "Σ MAE [Nm]", digits=2, paper=lambda ref: float(sum(ref["mae"]))),
    "pct": MetricSpec(lambda m: m["pct_max"], "Err J{j} [%]", per_joint=True, digits=1, paper=lambda ref: ref["pct"]),
    "mean_pct": MetricSpec(lambda m: m["mean_pct_max"], "mean Err [%]", digits=1,
                           paper=lambda ref: float(np.mean(ref["pct"]))),
    "mean_pct_rms": MetricSpec(lambda m: float(np.nanmean(m["pct_rms"])), "MAE/RMS τ [%]", digits=1),
    "sum_rmse": MetricSpec(lambda m: m["sum_rmse"], "Σ RMSE [Nm]", digits=2, show=False),
    "max_op": MetricSpec(lambda m: m["max_op"], "max |τ| J{j} [Nm]", per_joint=True, spread=False, show=False),
}
#: The metric that orders the rows and names the best predictor (the paper's "cumulative error").
RANK_METRIC = "sum_mae"


# --- records ---------------------------------------------------------------------------------------------------------
def record_status(rec: dict) -> str:
    """``"ok" | "not_converged" | "failed"`` of one record (an old record without the field: from its content)."""
    status = rec.get("status")
    if status is not None:
        if status not in STATUSES:
            raise ValueError(f"record {_describe(rec)}: unknown status {status!r}; valid: {', '.join(STATUSES)}")
        return status
    if "metrics" not in rec or rec.get("failure"):
        return "failed"
    training = rec.get("training") or {}
    return "not_converged" if training.get("converged") is False else "ok"


def training_summary(rec: dict) -> dict | None:
    """Best epoch (0: the initialised network), samples seen at it, epochs run, stop reason of a network unit;
    None for other predictors."""
    tr = rec.get("training")
    if not tr:
        return None
    hist = tr.get("history") or []
    best = tr.get("best_epoch")
    if best == 0:  # epoch 0 is the initialised network: nothing seen yet
        at: dict = {"samples_seen": 0}
    else:
        at = next((h for h in hist if h.get("epoch") == best), hist[-1] if hist else {})
    return {"best_epoch": best, "samples_seen": at.get("samples_seen"), "epochs": len(hist),
            "stop_reason": tr.get("stop_reason"), "converged": tr.get("converged")}


def _describe(rec: dict) -> str:
    return "/".join(str(rec.get(k, "?")) for k in ("split", "task", "predictor", "seed", "window"))


# --- aggregation -----------------------------------------------------------------------------------------------------
def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return math.nan, math.nan
    return float(np.mean(arr)), float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0


def _combined_status(statuses: Sequence[str]) -> str:
    return "failed" if "failed" in statuses else "not_converged" if "not_converged" in statuses else "ok"


def aggregate(records: Iterable[dict], subset: str = "all") -> pd.DataFrame:
    """One row per (split, task, predictor, window, noise_scale, filter): mean and std over seeds of each metric.

    Besides the :data:`METRICS` columns: ``n_seeds``, ``seeds``, ``status`` (failed if any seed failed, else
    not_converged if any seed did not converge, else ok), ``n_failed``, ``n_not_converged``, ``failure`` (the
    reasons, by seed), ``n_joints``, ``n_samples`` and, for networks, ``best_epoch``, ``samples_seen`` (at the best
    epoch; both with ``_std``), ``epochs`` (mean epochs run) and ``stop_reason``. A failed row has no metric values
    (NaN): a number from the seeds that did finish would read as the row's result. Records that were scored but
    lack ``subset`` are left out; failed records appear in every subset.
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        if record_status(r) != "failed" and subset not in r["metrics"]:
            continue
        groups[tuple(r.get(f, "") for f in KEY_FIELDS)].append(r)
    rows = []
    for key, rs in groups.items():
        rs = sorted(rs, key=lambda r: (str(type(r.get("seed"))), r.get("seed")))
        statuses = [record_status(r) for r in rs]
        status = _combined_status(statuses)
        row: dict = dict(zip(KEY_FIELDS, key))
        row.update(n_seeds=len(rs), seeds=",".join(str(r.get("seed")) for r in rs), status=status,
                   n_failed=statuses.count("failed"), n_not_converged=statuses.count("not_converged"),
                   failure="; ".join(f"seed {r.get('seed')}: {r.get('failure') or 'no metrics recorded'}"
                                     for r, s in zip(rs, statuses) if s == "failed"))
        scored = [r["metrics"][subset] for r, s in zip(rs, statuses) if s != "failed"]
        if scored:
            n = len(scored[0]["mae"])
            row["n_joints"] = n
            if status != "failed":
                row["n_samples"] = scored[0]["n_samples"]
                for name, spec in METRICS.items():
                    values = [spec.source(m) for m in scored]
                    for j, col in enumerate(spec.columns(name, n)):
                        xs = [float(v[j]) for v in values] if spec.per_joint else [float(v) for v in values]
                        if spec.spread:
                            row[col], row[col + "_std"] = _mean_std(xs)
                        else:
                            row[col] = xs[0]
        trained = [t for t in (training_summary(r) for r in rs) if t is not None]
        if trained:
            row["best_epoch"], row["best_epoch_std"] = _mean_std([t["best_epoch"] for t in trained])
            row["samples_seen"], row["samples_seen_std"] = _mean_std([t["samples_seen"] for t in trained])
            row["epochs"] = float(np.mean([t["epochs"] for t in trained]))
            row["stop_reason"] = ",".join(sorted({str(t["stop_reason"]) for t in trained if t["stop_reason"]}))
        rows.append(row)
    return pd.DataFrame(rows)


def expand_parts(records: Iterable[dict]) -> list[dict]:
    """One record per test part for records scored in parts (``test_parts``), the part's name as ``split`` and
    ``unit_split`` the split it was trained in; other records unchanged (failed records of a split with parts
    stand for every part, via the split's ``parts`` in ``part_names``)."""
    out = []
    for r in records:
        parts = r.get("test_parts")
        if not parts:
            out.append(r)
            continue
        for name, m in parts.items():
            out.append({**{k: v for k, v in r.items() if k != "test_parts"}, "split": name, "metrics": m,
                        "unit_split": r.get("split")})
    return out


def expand_failed_parts(records: Iterable[dict], part_names: dict[str, list[str]]) -> list[dict]:
    """Failed records (no metrics, so no ``test_parts``) of a split with parts, repeated for each part
    (``part_names``: unit split -> its parts), so a failure shows in every table it would have been in."""
    out = []
    for r in records:
        names = part_names.get(r.get("split"), [])
        if record_status(r) == "failed" and names and not r.get("test_parts"):
            out += [{**r, "split": n, "unit_split": r.get("split")} for n in names]
        else:
            out.append(r)
    return out


def fold_aggregate(agg: pd.DataFrame) -> pd.DataFrame:
    """Rows of fold splits (``<base>~fold<i>``) pooled per base (and predictor, task, window, noise scale,
    filter); other rows unchanged. Metric columns: the mean over folds of the per-fold means; ``<col>_std``: the
    seed spread, the mean over folds of the per-fold seed std; ``<col>_fold_std``: the std over folds (ddof 1) of
    the per-fold means. ``n_folds``, ``folds`` (the fold numbers present), ``n_samples`` summed over folds, status
    the worst over folds (a failed fold makes the pooled row failed: no number), failures joined by fold."""
    from benchmark.data.splits import parse_fold

    if agg.empty or "split" not in agg:
        return agg
    parsed = [parse_fold(str(s)) for s in agg["split"]]
    is_fold = np.array([f is not None for _, f in parsed], dtype=bool)
    if not is_fold.any():
        return agg
    rest = agg[~is_fold]
    folds = agg[is_fold].copy()
    folds["_base"] = [b for (b, f), k in zip(parsed, is_fold) if k]
    folds["_fold"] = [f for (b, f), k in zip(parsed, is_fold) if k]
    keys = ["_base"] + [k for k in KEY_FIELDS if k != "split"]
    metric_cols = []
    n = _n_joints(folds)
    for name, spec in METRICS.items():
        metric_cols += spec.columns(name, n)
    rows = []
    for _, g in folds.groupby(keys, dropna=False, sort=False):
        first = g.iloc[0]
        row: dict = {k: first[k] for k in KEY_FIELDS if k != "split"}
        row["split"] = first["_base"]
        statuses = [row_status(r) for _, r in g.iterrows()]
        row["status"] = _combined_status(statuses)
        row["n_folds"] = len(g)
        row["folds"] = ",".join(str(int(f)) for f in sorted(g["_fold"]))
        row["n_seeds"] = int(g["n_seeds"].min())
        row["seeds"] = str(first.get("seeds", ""))
        for c in ("n_failed", "n_not_converged"):
            if c in g:
                row[c] = int(g[c].fillna(0).sum())
        fails = [f"fold {int(r['_fold'])}: {r['failure']}" for _, r in g.iterrows()
                 if isinstance(r.get("failure"), str) and r.get("failure")]
        row["failure"] = "; ".join(fails)
        if "n_joints" in g and g["n_joints"].notna().any():
            row["n_joints"] = int(g["n_joints"].max())
        if row["status"] != "failed":
            if "n_samples" in g:
                row["n_samples"] = float(g["n_samples"].sum())
            for col in metric_cols:
                if col not in g:
                    continue
                vals = g[col].astype(float).to_numpy()
                row[col] = float(np.mean(vals))
                if col + "_std" in g:
                    row[col + "_std"] = float(np.nanmean(g[col + "_std"].astype(float).to_numpy()))
                row[col + "_fold_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        for c in ("best_epoch", "samples_seen", "epochs"):
            if c in g and g[c].notna().any():
                row[c] = float(g[c].mean())
                if c + "_std" in g:
                    row[c + "_std"] = float(g[c].std(ddof=1)) if len(g) > 1 else 0.0
        if "stop_reason" in g:
            row["stop_reason"] = ",".join(sorted({x for s in g["stop_reason"].dropna() for x in str(s).split(",")
                                                  if x}))
        rows.append(row)
    return pd.concat([rest, pd.DataFrame(rows)], ignore_index=True)


def _is_missing(x: object) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x)) or x is pd.NA


def _get(row: pd.Series, col: str, default: object = None) -> object:
    value = row.get(col, default)
    return default if _is_missing(value) else value


def row_status(row: pd.Series) -> str:
    """Status of an aggregated row (an aggregate written before statuses existed: "ok")."""
    return str(_get(row, "status", "ok"))


def best_row(agg: pd.DataFrame, split: str, task: str, window: int | None = None,
             noise_scale: float | None = None, filter: str | None = None) -> pd.Series | None:
    """The best **converged** row of a (split, task) by :data:`RANK_METRIC` (only rows with acceleration filter
    ``filter`` when given, e.g. the task's default); None when no row qualifies."""
    if agg.empty:
        return None
    sel = agg[(agg["split"] == split) & (agg["task"] == task)]
    if filter is not None:
        sel = sel[sel["filter"] == filter]
    if window is not None:
        sel = sel[sel["window"] == window]
    if noise_scale is not None:
        sel = sel[sel["noise_scale"] == noise_scale]
    if "status" in sel:
        sel = sel[sel["status"].fillna("ok") == "ok"]
    sel = sel[sel[RANK_METRIC].notna()] if RANK_METRIC in sel else sel.iloc[0:0]
    if sel.empty:
        return None
    return sel.sort_values(RANK_METRIC).iloc[0]


def filter_label(filt: str, default_filter: str | None) -> str:
    """`` [zero-phase]`` for a row whose filter differs from the table's default; empty otherwise."""
    if not filt or filt == "-" or default_filter is None or filt == default_filter:
        return ""
    return f" [{FILTER_LABELS.get(filt, filt)}]"


def default_filter_of(filters: Iterable[str]) -> str | None:
    """The most common filter of a table's rows (its default when the caller does not name one)."""
    counts = Counter(f for f in filters if f and f != "-")
    return counts.most_common(1)[0][0] if counts else None


# --- display ---------------------------------------------------------------------------------------------------------
def _pm(mean: float, std: float, digits: int = 2) -> str:
    if _is_missing(mean):
        return "-"
    return f"{mean:.{digits}f}" if _is_missing(std) or std == 0 else f"{mean:.{digits}f} ± {std:.{digits}f}"


def _digits(spec: MetricSpec, values: Iterable[float]) -> int:
    if spec.digits is not None:
        return spec.digits
    vals = [abs(v) for v in values if not _is_missing(v)]
    return 2 if not vals or min(vals) >= 1.0 else 3


def _count(x: float) -> str:
    """A sample count, short: 950, 14.3k, 2.1M."""
    if _is_missing(x):
        return "-"
    for div, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= div:
            return f"{x / div:.3g}{suffix}"
    return f"{x:.0f}"


def _epochs(mean: float, std: float) -> str:
    """A best epoch over seeds: ``7`` when every seed agrees, else ``6.5 ± 0.7``."""
    if _is_missing(mean):
        return "-"
    if (_is_missing(std) or std == 0) and float(mean).is_integer():
        return f"{mean:.0f}"
    return _pm(mean, std, 1)


def _n_joints(sel: pd.DataFrame) -> int:
    if "n_joints" in sel and sel["n_joints"].notna().any():
        return int(sel["n_joints"].max())
    n = 0
    while f"mae{n + 1}" in sel and sel[f"mae{n + 1}"].notna().any():
        n += 1
    return n


def display_columns(n_joints: int) -> list[tuple[str, str, str]]:
    """``(metric name, aggregate column, header)`` of every shown metric column, in display order."""
    out = []
    for name, spec in METRICS.items():
        if spec.show:
            out += list(zip([name] * n_joints, spec.columns(name, n_joints), spec.headers(n_joints)))
    return out


def rank_header(n_joints: int) -> str:
    """The header of the rank metric's column (for readers of a display table)."""
    return METRICS[RANK_METRIC].headers(n_joints)[0]


def paper_table(agg: pd.DataFrame, split: str, task: str, window: int, noise_scale: float,
                noise_floor: dict | None = None, n_joints: int | None = None, with_paper: bool = True,
                default_filter: str | None = None, rank_other_filters: bool = False) -> pd.DataFrame:
    """A display table (strings) for one split and task in the paper's layout, predictors as rows.

    Rows: converged ones by :data:`RANK_METRIC` (ranked 1, 2, ...), converged rows with another acceleration filter
    than ``default_filter`` (labelled, e.g. ``tcn [zero-phase]``; not ranked unless ``rank_other_filters``: a
    look-ahead filter gives a predictor information the others lack), then not-converged ones (name + "†", never
    ranked), then failed ones (FAILED with the reason in ``note``), then the references: ``noise_floor`` (metrics
    dict of measured vs noise-free torque on the same samples) and, with ``with_paper``, the paper's published
    values (real CURA6 data; forecast task, same number of joints only). ``n_joints``: from the metrics when None.
    ``default_filter``: the table's acceleration filter (the most common one when None). ``df.attrs["best"]`` maps
    a column to the row index of its best ranked value (bold in Markdown and LaTeX); :func:`table_notes` gives the
    footnotes.
    """
    if agg.empty:
        return pd.DataFrame()
    sel = agg[(agg["split"] == split) & (agg["task"] == task) & (agg["window"] == window)
              & (agg["noise_scale"] == noise_scale)].copy()
    if sel.empty:
        return pd.DataFrame()
    n = n_joints or _n_joints(sel)
    filt0 = default_filter or default_filter_of(sel["filter"])
    order = {"ok": 1, "not_converged": 2, "failed": 3}  # 0: the ranked rows

    def ranked(r: pd.Series) -> bool:
        return row_status(r) == "ok" and (rank_other_filters or not filter_label(str(r["filter"]), filt0))

    sel["_order"] = [0 if ranked(r) else order[row_status(r)] for _, r in sel.iterrows()]
    rank_col = METRICS[RANK_METRIC].columns(RANK_METRIC, n)[0]
    sel["_rank_value"] = sel[rank_col] if rank_col in sel else math.nan
    sel = sel.sort_values(["_order", "_rank_value"], na_position="last")
    shown = display_columns(n)
    digits = {col: _digits(METRICS[name], sel[col] if col in sel else []) for name, col, _ in shown}
    has_training = "best_epoch" in sel and sel["best_epoch"].notna().any()
    has_folds = "n_folds" in sel and sel["n_folds"].notna().any()
    columns = ["predictor", "filter", "seeds"] + (["folds"] if has_folds else []) + ["status", "rank"]
    columns += ["best epoch", "samples seen"] if has_training else []
    columns += [h for _, _, h in shown] + ["note"]
    rows: list[dict] = []
    ranked_values: dict[str, list[tuple[float, int]]] = defaultdict(list)
    rank = 0
    for _, r in sel.iterrows():
        is_ranked = ranked(r)
        rank += is_ranked
        rows.append(_predictor_row(r, filt0, rank if is_ranked else None, shown, digits, has_folds, has_training,
                                   ranked_values, len(rows)))
    if noise_floor is not None:
        rows.append(_noise_floor_row(noise_floor, shown, digits, n))
    rows += _paper_rows(split, task, n, shown, filt0) if with_paper else []
    df = pd.DataFrame(rows, columns=columns).fillna("")
    for col in columns:
        df[col] = df[col].astype(str)
    df.attrs["best"] = {h: min(v)[1] for h, v in ranked_values.items() if v}
    df.attrs["default_filter"] = filt0 or ""
    return df


def _predictor_row(r: pd.Series, filt0: str | None, rank: int | None, shown: list, digits: dict, has_folds: bool,
                   has_training: bool, ranked_values: dict, index: int) -> dict:
    """The display row of one predictor of :func:`paper_table` (``rank``: its rank, None where not ranked); the
    ranked values go to ``ranked_values`` (header -> ``(value to minimise, row index)``)."""
    status = row_status(r)
    name = r["predictor"] + filter_label(str(r["filter"]), filt0)
    name += NOT_CONVERGED_MARK if status == "not_converged" else ""
    row = {"predictor": name, "filter": r["filter"], "seeds": int(r["n_seeds"]), "status": STATUS_LABELS[status]}
    if has_folds:
        row["folds"] = int(_get(r, "n_folds", 1))
    is_ranked = rank is not None
    row["rank"] = str(rank) if is_ranked else "-"
    if has_training:  # a failed row shows no number at all
        ok_row = status != "failed"
        row["best epoch"] = _epochs(_get(r, "best_epoch", math.nan), _get(r, "best_epoch_std", 0.0)) if ok_row \
            else "-"
        row["samples seen"] = _count(_get(r, "samples_seen", math.nan)) if ok_row else "-"
    for name_, col, header in shown:
        spec = METRICS[name_]
        if status == "failed":
            row[header] = FAILED_TEXT if name_ == RANK_METRIC else "-"
            continue
        mean = _get(r, col, math.nan)
        row[header] = _pm(mean, _get(r, col + "_std", 0.0) if spec.spread else 0.0, digits[col])
        fold_std = _get(r, col + "_fold_std", None)
        if fold_std is not None and spec.spread and not _is_missing(mean):
            row[header] += f" [folds ± {float(fold_std):.{digits[col]}f}]"
        if is_ranked and not _is_missing(mean):
            ranked_values[header].append((float(mean) if spec.lower_is_better else -float(mean), index))
    if status == "failed":
        row["note"] = str(_get(r, "failure", "")) or "no metrics recorded"
    elif status == "not_converged":
        stop = _get(r, "stop_reason", "")
        row["note"] = f"not converged (stop: {stop})" if stop else "not converged"
    elif not is_ranked:
        row["note"] = "other filter: not ranked"
    else:
        row["note"] = ""
    return row


def _noise_floor_row(noise_floor: dict, shown: list, digits: dict, n: int) -> dict:
    """The reference row of :func:`paper_table`: the metrics of measured vs noise-free torque."""
    row = {"predictor": "noise floor (measured vs noise-free τ)", "filter": "-", "seeds": 1, "status": "reference",
           "rank": "-", "note": ""}
    for name_, _col, header in shown:
        spec = METRICS[name_]
        value = spec.source(noise_floor)
        vals = list(value) if spec.per_joint else [value]
        j = header_index(name_, header, n)
        row[header] = _pm(float(vals[j]), 0.0, digits[spec.columns(name_, n)[j]])
    return row


def _paper_rows(split: str, task: str, n: int, shown: list, filt0: str | None) -> list[dict]:
    """The paper's published rows of :func:`paper_table` (real CURA6 data; forecast task, same number of joints
    only; none otherwise)."""
    ref = PAPER_TABLES.get(split)
    if ref is None or task != "forecast" or len(ref["mae"]) != n:
        return []
    label = "CNN-TCN optimised input (paper, REAL CURA6)" if split == "low_speed_multi_load" else (
        "CNN-TCN (paper, REAL CURA6)")
    row = {"predictor": label + filter_label("zero_phase", filt0), "filter": "zero_phase", "seeds": "-",
           "status": "reference", "rank": "-", "note": "published values on the real robot, other samples"}
    for name_, _col, header in shown:
        spec = METRICS[name_]
        if spec.paper is None:
            row[header] = "-"
            continue
        value = spec.paper(ref)
        if spec.per_joint:
            row[header] = f"{list(value)[header_index(name_, header, n)]:g}"
        else:
            row[header] = f"{float(value):.{spec.digits if spec.digits is not None else 2}f}"
    rows = [row]
    for other, total in ref.get("other_sums", {}).items():
        rows.append({"predictor": other + ", REAL CURA6", "filter": "-", "seeds": "-", "status": "reference",
                     "rank": "-", rank_header(n): f"{total:g}", "note": "published sum only"})
    return rows


def header_index(name: str, header: str, n_joints: int) -> int:
    """Position of ``header`` among the headers of metric ``name`` (the joint index of a per-joint column)."""
    return METRICS[name].headers(n_joints).index(header)


def table_notes(df: pd.DataFrame, default_filter: str | None = None) -> list[str]:
    """The footnotes of a display table, read from its content (so they survive a CSV round trip)."""
    if df.empty or "predictor" not in df:
        return []
    notes = []
    status = df["status"] if "status" in df else pd.Series([""] * len(df))
    note = df["note"] if "note" in df else pd.Series([""] * len(df))
    nc = [f"{p.rstrip(NOT_CONVERGED_MARK)} ({n.replace('not converged', '').strip(' ()') or 'no reason given'})"
          for p, s, n in zip(df["predictor"], status, note) if s == STATUS_LABELS["not_converged"]]
    if nc:
        notes.append(f"{NOT_CONVERGED_MARK} not converged, so not ranked: " + "; ".join(nc) + ".")
    failed = [f"{p}: {n}" for p, s, n in zip(df["predictor"], status, note) if s == STATUS_LABELS["failed"]]
    if failed:
        notes.append("FAILED, no metrics: " + "; ".join(failed) + ".")
    labels = sorted({lab for lab in FILTER_LABELS.values() for p in df["predictor"] if f"[{lab}]" in p})
    if labels:
        default = default_filter or df.attrs.get("default_filter") or default_filter_of(
            [f for f, p in zip(df.get("filter", []), df["predictor"]) if "[" not in p])
        default_txt = FILTER_LABELS.get(default, default) if default else "the table's"
        notes.append(", ".join(f"[{lab}]" for lab in labels) + f": rows with another acceleration filter than the "
                     f"table's default ({default_txt}), not ranked against it; zero-phase is the paper's look-ahead "
                     "preprocessing.")
    if "folds" in df:
        notes.append("folds: each value is the mean over the rotating test folds (whole runs held out); ± the "
                     "spread over seeds (mean over folds), [folds ± the spread over folds].")
    if "rank" in df and (df["rank"] == "1").any():
        notes.append("rank: converged rows with the table's filter ordered by " + _rank_header_of(df)
                     + "; not-converged and failed rows are never ranked.")
    return notes


def _rank_header_of(df: pd.DataFrame) -> str:
    return next((c for c in df.columns if c.startswith(METRICS[RANK_METRIC].label.split(" [")[0])),
                METRICS[RANK_METRIC].label)


def caption_with_notes(caption: str, df: pd.DataFrame) -> str:
    """The caption followed by the table's footnotes."""
    notes = table_notes(df)
    return caption if not notes else caption + ". " + " ".join(notes)


def _md_cell(text: object) -> str:
    return str(text).replace("|", r"\|")


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub Markdown table; the best converged value of each column in bold."""
    cols = list(df.columns)
    best = df.attrs.get("best", {})
    lines = ["| " + " | ".join(_md_cell(c) for c in cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for i, (_, r) in enumerate(df.iterrows()):
        cells = [f"**{_md_cell(r[c])}**" if best.get(c) == i and r[c] else _md_cell(r[c]) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_LATEX_ESCAPE = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$",
                 "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "±": r"$\pm$",
                 "Σ": r"$\Sigma$", "τ": r"$\tau$", "†": r"$^\dagger$", "|": r"$|$"}


def _tex(s: object) -> str:
    return "".join(_LATEX_ESCAPE.get(ch, ch) for ch in str(s))


def to_latex(df: pd.DataFrame, caption: str) -> str:
    """A LaTeX table (booktabs-free); the best converged value of each column in bold."""
    cols = list(df.columns)
    best = df.attrs.get("best", {})
    lines = [r"\begin{table}[ht]", r"\centering\scriptsize", rf"\caption{{{_tex(caption)}}}",
             r"\begin{tabular}{" + "l" * len(cols) + "}", r"\hline", " & ".join(_tex(c) for c in cols) + r" \\",
             r"\hline"]
    for i, (_, r) in enumerate(df.iterrows()):
        cells = [rf"\textbf{{{_tex(r[c])}}}" if best.get(c) == i and r[c] else _tex(r[c]) for c in cols]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\hline", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def write_table(df: pd.DataFrame, stem: Path, caption: str) -> list[Path]:
    """Write ``stem``.csv/.md/.tex atomically (the footnotes of :func:`table_notes` join the caption); return paths."""
    from identification.files import atomic_write_text

    stem.parent.mkdir(parents=True, exist_ok=True)
    full = caption_with_notes(caption, df)
    paths = []
    for ext, text in ((".csv", df.to_csv(index=False)), (".md", f"**{full}**\n\n" + to_markdown(df)),
                      (".tex", to_latex(df, full))):
        p = stem.with_suffix(ext)
        atomic_write_text(p, text)
        paths.append(p)
    return paths
