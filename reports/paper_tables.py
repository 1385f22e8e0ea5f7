"""The report's tables other than the headline, as :class:`reports.typeset.Table` (one model for the PDF and HTML).

* :func:`paper_form` -- Tables III-V as the paper prints them: joints as columns, an MAE [Nm] and an Error [%] row
  per model (the paper's four models, persistence, ARX, the best classical model, the best hybrid), the noise floor
  and the paper's published row (REAL CURA6, other samples) beside them.
* :func:`motion_table` -- Σ MAE on all, moving and resting samples per predictor and split, for one task.
* :func:`wide_table` -- a written every-metric table (``tables/*.csv``) for the appendix.
* :func:`detection_table` -- contacts detected at matched measured false alarms, per detector, split and task.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pandas as pd

from benchmark import tables as tables_mod
from reports import headline as hl
from reports import results as R
from reports.typeset import Cell, Table

NC = tables_mod.NOT_CONVERGED_MARK


def _num(x: object) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return v


def _rows_of(agg: pd.DataFrame, split: str, task: str, default_filter: str | None) -> pd.DataFrame:
    if agg.empty:
        return agg
    sel = agg[(agg["split"] == split) & (agg["task"] == task)]
    if default_filter is not None and "filter" in sel:
        sel = sel[sel["filter"] == default_filter]
    return sel


def _best_in(sel: pd.DataFrame, names: list[str]) -> pd.Series | None:
    ok = sel[sel["predictor"].isin(names) & (sel["status"].fillna("ok") == "ok")] if "status" in sel else \
        sel[sel["predictor"].isin(names)]
    ok = ok[ok[tables_mod.RANK_METRIC].notna()] if tables_mod.RANK_METRIC in ok else ok.iloc[0:0]
    return None if ok.empty else ok.sort_values(tables_mod.RANK_METRIC).iloc[0]


def paper_models(sel: pd.DataFrame) -> list[tuple[str, pd.Series]]:
    """The rows of a Table III-V page, in order: the paper's models, persistence, ARX, the best classical model,
    the best hybrid (each once; a role with no row is left out). Labels carry the role and the predictor."""
    names = list(sel["predictor"])
    picked: list[tuple[str, pd.Series]] = []
    used: set[str] = set()

    def add(label: str, row: pd.Series | None) -> None:
        if row is not None and row["predictor"] not in used:
            picked.append((label, row))
            used.add(row["predictor"])

    for name, label in hl.PAPER_MODELS:
        rows = sel[sel["predictor"] == name]
        add(label, rows.iloc[0] if len(rows) else None)
    per = sel[sel["predictor"] == "persistence"]
    add("persistence", per.iloc[0] if len(per) else None)
    for role, fam_names in (("ARX", [n for n in names if hl._base_name(n) == "arx"]),
                            ("best classical", [n for n in names if hl.family_of(n) == hl.CLASSICAL]),
                            ("best hybrid", [n for n in names if hl.family_of(n) == hl.SEMI])):
        row = _best_in(sel, fam_names)
        if row is None and fam_names:  # none converged: show the first, flagged
            rows = sel[sel["predictor"].isin(fam_names)]
            row = rows.iloc[0] if len(rows) else None
        if row is not None:
            add(f"{role}: {row['predictor']}" if role != "ARX" or row["predictor"] != "arx" else "ARX", row)
    return picked


def paper_form(res: dict, agg: pd.DataFrame, split: str, task: str = "forecast") -> Table | None:
    """Table III, IV or V (or the same form for any split) as the paper prints it; None without rows."""
    filters = R.default_filters(res, agg)
    sel = _rows_of(agg, split, task, filters.get(task))
    if sel.empty:
        return None
    n = int(sel["n_joints"].max()) if "n_joints" in sel and sel["n_joints"].notna().any() else 0
    if n == 0:
        return None
    header = [[("model", 1), ("", 1)] + [(str(j), 1) for j in range(1, n + 1)] + [("Σ / mean", 1)]]
    rows: list[list[Cell]] = []
    kinds: list[str] = []
    models = paper_models(sel)
    # the best converged value of each column, separately for the MAE and the Error rows
    best = _best_values(models, n)
    for label, r in models:
        status = tables_mod.row_status(r)
        name = label + (NC if status == "not_converged" else "")
        color = "firebrick" if status == "failed" else "#9a5200" if status == "not_converged" else None
        for q, what in (("mae", "MAE [Nm]"), ("pct", "Error [%]")):
            row = [Cell(name if q == "mae" else "", align="left", color=color, bold=False), Cell(what, align="left")]
            for j in range(1, n + 2):
                col = (f"mae{j}" if j <= n else "sum_mae") if q == "mae" else (f"pct{j}" if j <= n else "mean_pct")
                v = _num(r.get(col))
                if status == "failed":
                    text = tables_mod.FAILED_TEXT if j == n + 1 and q == "mae" else "-"
                elif not math.isfinite(v):
                    text = "-"
                elif q == "mae":
                    text = f"{v:.2f}" if j > n or v >= 1 else f"{v:.3f}"
                    if j == n + 1:
                        text += f" ± {R.spread_of(r):.2f}"
                else:
                    text = f"{v:.1f}"
                is_best = status == "ok" and math.isfinite(v) and abs(v - best.get((q, j), math.nan)) < 1e-12
                row.append(Cell(text, bold=is_best, color=color, sort=v))
            rows.append(row)
            kinds.append("data")
    ref_rows = _reference_rows(res, split, task, n)
    rows += ref_rows
    kinds += ["reference"] * len(ref_rows)
    ref = tables_mod.PAPER_TABLES.get(split)
    run = res.get("run", {})
    notes = [f"MAE per joint [Nm] and Error = MAE / maximum operating torque of the joint [%] (the paper's two rows), "
             f"mean over seeds; Σ: sum of the MAE over joints ± its spread over seeds; mean: mean Error over joints. "
             f"{R.task_label(task)} task, window {run.get('window', '?')}, {filters.get(task) or '?'} acceleration "
             f"filter. Bold: the best converged value of each column. {NC}: not converged (never ranked)."]
    if ref is not None and R.is_simulated(res):
        notes.append(f"Rows marked {R.PAPER_LABEL} are the paper's published values on the real CURA6 robot: a "
                     "reference, not a comparison on equal samples."
                     + (" The paper states Table V's sum as 22.61 Nm; its six values add up to 21.62 Nm (printed as "
                        "given)." if split == "multi_speed_high_load" else ""))
    return Table(header=header, rows=rows, kinds=kinds, notes=notes, repeat=2)


def _best_values(models: list, n: int) -> dict[tuple[str, int], float]:
    """The best converged value of each column of :func:`paper_form`, separately for the MAE and the Error rows:
    ``("mae" | "pct", column 1..n+1) -> value``."""
    best: dict[tuple[str, int], float] = {}
    for _, r in models:
        if tables_mod.row_status(r) != "ok":
            continue
        for j in range(1, n + 2):
            for q, col in (("mae", f"mae{j}" if j <= n else "sum_mae"), ("pct", f"pct{j}" if j <= n else "mean_pct")):
                v = _num(r.get(col))
                if math.isfinite(v):
                    best[(q, j)] = min(best.get((q, j), math.inf), v)
    return best


def _reference_rows(res: dict, split: str, task: str, n: int) -> list[list[Cell]]:
    """The reference rows of :func:`paper_form`: the noise floor, and on simulated data the paper's published
    values (forecast task, same number of joints)."""
    rows: list[list[Cell]] = []
    noise = R.default_noise(res)
    floor = (res.get("noise_floor") or {}).get(f"{split}@{noise:g}") if noise is not None else None
    if floor and len(floor.get("mae", [])) == n:
        for q, what, key, tot in (("mae", "MAE [Nm]", "mae", "sum_mae"), ("pct", "Error [%]", "pct_max",
                                                                          "mean_pct_max")):
            vals = list(floor.get(key, [])) + [floor.get(tot)]
            rows.append([Cell("noise floor (measured vs noise-free τ)" if q == "mae" else "", align="left"),
                         Cell(what, align="left")]
                        + [Cell("-" if not math.isfinite(_num(v)) else f"{_num(v):.2f}" if q == "mae"
                                else f"{_num(v):.1f}") for v in vals])
    ref = tables_mod.PAPER_TABLES.get(split)
    if R.is_simulated(res) and ref is not None and task == "forecast" and len(ref["mae"]) == n:
        model = "CNN-TCN optimised input" if split == "low_speed_multi_load" else "CNN-TCN"
        for q, what in (("mae", "MAE [Nm]"), ("pct", "Error [%]")):
            vals = list(ref[q]) + [sum(ref["mae"]) if q == "mae" else sum(ref["pct"]) / len(ref["pct"])]
            rows.append([Cell(f"{model}, paper ({R.PAPER_LABEL})" if q == "mae" else "", align="left"),
                         Cell(what, align="left")]
                        + [Cell(f"{v:g}" if k < n else f"{v:.2f}" if q == "mae" else f"{v:.1f}")
                           for k, v in enumerate(vals)])
        for other, total in ref.get("other_sums", {}).items():
            rows.append([Cell(f"{other} ({R.PAPER_LABEL})", align="left"), Cell("MAE [Nm]", align="left")]
                        + [Cell("") for _ in range(n)] + [Cell(f"{total:g}")])
    return rows


def motion_table(res: dict, task: str, sections: bool = False) -> Table | None:
    """Σ MAE of every predictor on all, moving and resting test samples, per split (columns), for one task.
    ``sections``: families as group headings (the PDF), else as a first column (sortable HTML)."""
    subsets = {s: R.main_aggregate(res, s) for s in ("all", "moving", "resting")}
    agg = subsets["all"]
    if agg.empty or not (agg["task"] == task).any():
        return None
    filters = R.default_filters(res, agg)
    splits = [s for s in R.ordered(list(agg["split"]), R.split_order(res)) if
              ((agg["split"] == s) & (agg["task"] == task)).any()]
    present = [k for k in ("all", "moving", "resting") if not subsets[k].empty]
    if present == ["all"]:
        return None
    lead = [] if sections else [("family", 1)]
    header = [[("", 1)] * len(lead) + [("", 1)] + [(R.split_label(s, res), len(present)) for s in splits],
              lead + [("predictor", 1)] + [(k, 1) for _ in splits for k in present]]
    names: dict[str, dict[tuple[str, str], tuple[float, float, str]]] = {}
    for k in present:
        a = subsets[k]
        for _, r in a[a["task"] == task].iterrows():
            name = r["predictor"] + tables_mod.filter_label(str(r.get("filter", "")), filters.get(task))
            names.setdefault(name, {})[(r["split"], k)] = (_num(r.get(tables_mod.RANK_METRIC)), R.spread_of(r),
                                                           tables_mod.row_status(r))
    order = sorted(names, key=hl.order_key)
    best: dict[tuple[str, str], float] = {}
    for name in order:
        if "[" in name:
            continue
        for key, (v, _s, st) in names[name].items():
            if st == "ok" and math.isfinite(v):
                best[key] = min(best.get(key, math.inf), v)
    rows, kinds, last = [], [], None
    for name in order:
        fam = hl.family_of(name)
        if sections and fam != last:
            rows.append([Cell(fam, align="left", color=hl.FAMILY_COLORS[fam])])
            kinds.append("section")
        row = ([] if sections else [Cell(fam, align="left", color=hl.FAMILY_COLORS[fam])]) + [Cell(name, align="left")]
        last = fam
        for s in splits:
            for k in present:
                v, sp, st = names[name].get((s, k), (math.nan, 0.0, ""))
                if st == "failed":
                    row.append(Cell(tables_mod.FAILED_TEXT, color="firebrick", sort=math.inf))
                    continue
                text = "" if not math.isfinite(v) else f"{v:.2f}" + (NC if st == "not_converged" else "")
                row.append(Cell(text, sort=v, bold="[" not in name and st == "ok" and math.isfinite(v)
                                and abs(v - best.get((s, k), math.nan)) < 1e-12,
                                color="#9a5200" if st == "not_converged" else None))
        rows.append(row)
        kinds.append("data")
    notes = ["Σ MAE [Nm] over joints, mean over seeds, on all test samples and on the moving / resting ones "
             "(benchmark/data/motion.py). Bold: the best converged value of the column (default filter)."]
    return Table(header=header, rows=rows, kinds=kinds, notes=notes, repeat=len(lead) + 1, sortable=not sections)


def best_from_csv(df: pd.DataFrame) -> dict[str, int]:
    """The row index of the best ranked value of each metric column of a written display table (the bold of its
    Markdown), read back from its text: ranked rows only (``rank`` a number)."""
    if "rank" not in df:
        return {}
    ranked = [i for i, r in enumerate(df["rank"]) if str(r).isdigit()]
    out = {}
    for c in df.columns:
        if not any(tok in c for tok in ("[Nm]", "[%]")):
            continue
        vals = [(_num(str(df[c].iloc[i]).split(" ")[0]), i) for i in ranked]
        vals = [(v, i) for v, i in vals if math.isfinite(v)]
        if vals:
            out[c] = min(vals)[1]
    return out


def wide_table(path: Path) -> tuple[Table, pd.DataFrame]:
    """A written display table (CSV) as a :class:`Table` for the appendix (the ``note`` column becomes footnotes)
    and the frame read (read once per :func:`reports.results.shared` block while the file is unchanged; each
    caller gets its own copy)."""
    st = Path(path).stat()
    return R.memo(("wide_table", str(Path(path).resolve()), st.st_mtime_ns, st.st_size), lambda: _wide_table(path),
                  _copy_wide)


def _copy_wide(read: tuple[Table, pd.DataFrame]) -> tuple[Table, pd.DataFrame]:
    """A caller's own copy of a read table: its lists and frame copied (the cells are shared: no caller changes
    one)."""
    table, df = read
    return replace(table, rows=[list(r) for r in table.rows], kinds=list(table.kinds), notes=list(table.notes),
                   header=[list(h) for h in table.header]), df.copy()


def _wide_table(path: Path) -> tuple[Table, pd.DataFrame]:
    from reports.typeset import from_frame

    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    best = best_from_csv(df)
    shown = df.drop(columns=[c for c in ("note", "filter") if c in df.columns])
    table = from_frame(shown, best={c: i for c, i in best.items() if c in shown.columns})
    return table, df


def detection_table(res: dict) -> Table | None:
    """Contacts detected [%] at matched measured false alarms, per detector (rows: predictors in family order, then
    the observer and the oracle) and split x task (columns)."""
    det = res.get("detection") or {}
    splits = det.get("splits") or {}
    cols = [(s, t) for s in R.ordered(list(splits), R.split_order(res)) for t in
            R.ordered(list(splits[s].get("tasks") or {}), list(tables_mod.TASK_LABELS))]
    if not cols:
        return None
    values: dict[str, dict[tuple[str, str], str]] = {}
    for s, t in cols:
        for r in (splits[s]["tasks"][t].get("rows") or []):
            key = next((k for k in r if k.startswith("detected @")), None)
            if key is not None:
                values.setdefault(str(r.get("detector")), {})[(s, t)] = str(r.get(key, ""))
    refs = [n for n in values if n.startswith(("momentum observer", "oracle"))]
    order = sorted((n for n in values if n not in refs), key=hl.order_key) + refs
    bests: dict[tuple[str, str], float] = {}
    for n in order:
        if n in refs:
            continue
        for c, v in values[n].items():
            if math.isfinite(_num(v)):
                bests[c] = max(bests.get(c, -math.inf), _num(v))
    header = [[("", 1)] + [(R.split_label(s, res), sum(1 for c in cols if c[0] == s))
                           for s in dict.fromkeys(s for s, _ in cols)],
              [("detector", 1)] + [(R.task_head(t), 1) for _, t in cols]]
    rows, kinds = [], []
    for n in order:
        rows.append([Cell(n, align="left")] + [Cell(values[n].get(c, ""), sort=_num(values[n].get(c)),
                                                    bold=n not in refs and _num(values[n].get(c)) == bests.get(c))
                                               for c in cols])
        kinds.append("reference" if n in refs else "data")
    rate = ", ".join(f"{R.split_label(s, res)}: {_num(splits[s].get('matched_rate_per_h')):.3g}/h"
                     for s in dict.fromkeys(s for s, _ in cols))
    notes = [f"Contacts detected [%] with thresholds for {det.get('false_alarms_per_h', 1):g} false alarm(s)/h set on "
             f"validation, at matched false alarms measured on the contact-free test samples ({rate}). Bold: the best "
             "predictor of the column. The momentum observer and the oracle (noise-free torque) are references. "
             "ROC curves and residual traces: appendix.pdf; every column: tables/detection_*.csv."]
    return Table(header=header, rows=rows, kinds=kinds, notes=notes, repeat=1, sortable=True)
