"""One verdict across datasets: ``python -m benchmark compare OUT_DIR... [--out DIR]``.

Reads the ``results.json`` of finished runs and writes one row per dataset x split x task with the columns
persistence, ARX, best classical, best semi-parametric / kernel / hybrid and best network -- each the best
**converged** row of its family by the tables' rank metric (sum of MAE over joints [Nm]), with its spread over
seeds and, for folded splits, over folds -- and a written verdict per regime (in-distribution, load transfer, motion
transfer; :data:`benchmark.data.splits.REGIMES`). SIMULATED and MEASURED rows are never pooled: they are separate
tables and separate verdicts, and no number is ever averaged across datasets.

Only rows of the task's default acceleration filter, the run's main window and base noise scale enter (the same
samples within a split and task). A family with no converged row reads "-"; not-converged networks are counted in
the row's note, never ranked. A family "wins" a row when its mean is below every other family's by more than the
two spreads added (spread = sqrt(seed std^2 + fold std^2)) and by at least :data:`MIN_REL_MARGIN` of its value;
otherwise the row is a tie between those within reach.

:func:`run_comparison` is the same for one run (the tables stage stores it in ``results["compare"]`` and writes
``comparison.csv`` / ``comparison.md``; the report typesets it); :func:`compare_runs` pools the rows of several runs;
:func:`write` writes CSV and Markdown atomically.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from benchmark import tables as tables_mod
from benchmark.data.splits import REGIME_LABELS, REGIMES, VAL_LABELS

#: the least relative margin of a win (below it two families tie, whatever their spread)
MIN_REL_MARGIN = 0.01
#: the comparison's columns: family -> header
COLUMNS = {
    "persistence": "persistence",
    "arx": "ARX",
    "classical": "best classical",
    "semi_parametric": "best semi-parametric / kernel / hybrid",
    "network": "best network",
    "structured_network": "best structured network (Lagrangian)",
}
#: a predictor's ``family`` class tag (:data:`learners.base.FAMILIES`) -> its column; the two floors every table
#: holds are columns of their own, by the spec's names (``persistence``; ``arx`` and its ``_inc`` twin)
TAG_COLUMN = {"classical": "classical", "semi_parametric": "semi_parametric", "network": "network",
              "structured_network": "structured_network"}


def family(name: str) -> str:
    """The comparison column of a predictor name (``arx_inc``, ``tcn [zero-phase]`` ...): ``persistence`` and
    ``arx`` by name, every other registered name by its class's ``family`` tag; ``"other"`` when unknown."""
    from learners.registry import REGISTRY

    base = name.split(" [")[0]
    if base == "persistence":
        return "persistence"
    if base.removesuffix("_inc") == "arx":
        return "arx"
    if base not in REGISTRY:
        return "other"
    return TAG_COLUMN.get(REGISTRY[base][0].family, "other")


def _f(x: object) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return v


def _cell(row: pd.Series | None) -> dict | None:
    if row is None:
        return None
    col = tables_mod.RANK_METRIC
    return {"predictor": str(row["predictor"]), "mean": _f(row.get(col)),
            "seed_std": _f(row.get(col + "_std", 0.0)) if not pd.isna(row.get(col + "_std", 0.0)) else 0.0,
            "fold_std": _f(row.get(col + "_fold_std")) if not pd.isna(row.get(col + "_fold_std", math.nan))
            else None, "n_seeds": int(_f(row.get("n_seeds", 1)) or 1),
            "n_folds": None if pd.isna(row.get("n_folds", math.nan)) else int(row["n_folds"])}


def spread(cell: dict) -> float:
    """sqrt(seed std^2 + fold std^2) [Nm] of a cell."""
    return math.hypot(cell["seed_std"] or 0.0, cell["fold_std"] or 0.0)


def _fallback_info(agg: pd.DataFrame) -> dict:
    """Table splits of a results file written before ``splits_info`` existed: its aggregate's splits."""
    out = {}
    for s in dict.fromkeys(agg["split"]) if "split" in agg else []:
        out[str(s)] = {"regime": "in_distribution" if s in tables_mod.SPLIT_TABLES else "", "val_mode": "",
                       "val_label": "", "n_folds": None}
    return out


def run_comparison(dataset: dict, agg: pd.DataFrame, splits_info: dict | None, cfg: dict,
                   base_variant: float = 1.0) -> dict:
    """The comparison rows of one run: ``{"dataset", "label", "simulated", "rows": [...]}``, one row per table
    split (``splits_info``, :func:`benchmark.stages.tabulate.table_splits`) and task of ``cfg``, on the rows of the
    main tables' noise scale ``base_variant`` (:meth:`benchmark.datasets.base.Dataset.base_variant`)."""
    info = splits_info or _fallback_info(agg)
    s0 = float(base_variant)
    rows = []
    for split, si in info.items():
        for task in cfg["tasks"]:
            filt = cfg["accel_filter"][task]
            sel = agg[(agg["split"] == split) & (agg["task"] == task) & (agg["window"] == cfg["window"])
                      & (agg["noise_scale"] == s0) & (agg["filter"] == filt)] if not agg.empty else agg
            if sel.empty:
                continue
            fams = sel["predictor"].map(family)
            row: dict = {"dataset": dataset.get("name", ""), "label": dataset.get("label", ""),
                         "simulated": bool(dataset.get("simulated", False)), "split": split,
                         "regime": si.get("regime", ""), "task": task, "val_mode": si.get("val_mode", ""),
                         "n_folds": si.get("n_folds"), "n_samples": None}
            notes = []
            for fam in COLUMNS:
                part = sel[fams == fam]
                best = tables_mod.best_row(part, split, task) if len(part) else None
                row[fam] = _cell(best)
                if best is not None and row["n_samples"] is None and not pd.isna(best.get("n_samples", math.nan)):
                    row["n_samples"] = int(best["n_samples"])
                if len(part):
                    st = part["status"].fillna("ok") if "status" in part else pd.Series(["ok"] * len(part))
                    nc = list(part["predictor"][st == "not_converged"])
                    fl = list(part["predictor"][st == "failed"])
                    if nc:
                        notes.append(f"not converged, not ranked: {', '.join(nc)}")
                    if fl:
                        notes.append(f"failed: {', '.join(fl)}")
            row["note"] = "; ".join(notes)
            row["verdict"] = row_verdict(row)
            rows.append(row)
    return {"dataset": dataset.get("name", ""), "label": dataset.get("label", ""),
            "simulated": bool(dataset.get("simulated", False)), "rows": rows}


def row_verdict(row: dict) -> dict:
    """Which family wins the row: ``{"winner": family | None, "ties": [families within reach], "text": ...}``."""
    cells = {f: row[f] for f in COLUMNS if row.get(f) and not math.isnan(row[f]["mean"])}
    if not cells:
        return {"winner": None, "ties": [], "text": "no converged row"}
    best = min(cells, key=lambda f: cells[f]["mean"])
    b = cells[best]
    reach = [f for f, c in cells.items() if f != best and (c["mean"] - b["mean"] <= spread(b) + spread(c)
                                                            or c["mean"] - b["mean"] < MIN_REL_MARGIN * b["mean"])]
    others = sorted((c["mean"], f) for f, c in cells.items() if f != best)
    if reach:
        text = (f"tie: {COLUMNS[best]} ({b['predictor']}) {b['mean']:.2f} Nm within the spread (or "
                f"{100 * MIN_REL_MARGIN:g} %) of "
                + ", ".join(f"{COLUMNS[f]} ({cells[f]['predictor']}) {cells[f]['mean']:.2f}" for f in reach))
        return {"winner": None, "ties": [best] + reach, "text": text}
    nxt = others[0] if others else None
    if nxt is None:
        return {"winner": best, "ties": [], "text": f"{COLUMNS[best]} ({b['predictor']}) {b['mean']:.2f} Nm, the "
                "only family with a converged row"}
    total = spread(b) + spread(cells[nxt[1]])
    how = (f"beyond the spread ({total:.2f} Nm)" if total > 0 else
           f"no spread measured (one seed, one test set): a margin of >= {100 * MIN_REL_MARGIN:g} % only")
    text = (f"{COLUMNS[best]} ({b['predictor']}) {b['mean']:.2f} Nm, {100 * (1 - b['mean'] / nxt[0]):.1f} % below "
            f"the next family ({COLUMNS[nxt[1]]} {nxt[0]:.2f}), {how}")
    return {"winner": best, "ties": [], "text": text}


def compare_runs(runs: Iterable[dict]) -> dict:
    """The rows of several :func:`run_comparison` results and one verdict per data kind (MEASURED / SIMULATED) and
    regime: ``{"rows": [...], "verdicts": {kind: {regime: [lines]}}}``."""
    rows = [r for run in runs for r in run["rows"]]
    verdicts: dict[str, dict[str, list[str]]] = {}
    for kind, sim in (("MEASURED", False), ("SIMULATED", True)):
        mine = [r for r in rows if r["simulated"] == sim]
        if not mine:
            continue
        by_regime: dict[str, list[str]] = {}
        for regime in list(REGIMES) + [""]:
            rs = [r for r in mine if (r["regime"] or "") == regime]
            if not rs:
                continue
            lines = [f"{r['dataset']} {r['split']}, {r['task'].replace('_', ' ')}: {r['verdict']['text']}"
                     for r in rs]
            wins: dict[str, int] = {}
            for r in rs:
                key = r["verdict"]["winner"] or "tie"
                wins[key] = wins.get(key, 0) + 1
            summary = ", ".join(f"{COLUMNS.get(k, k)} {v}" for k, v in sorted(wins.items(), key=lambda kv: -kv[1]))
            lines.insert(0, f"{len(rs)} split x task rows; wins beyond the spread: {summary}.")
            by_regime[regime] = lines
        verdicts[kind] = by_regime
    sizes = {kind: [ln for run in runs if bool(run.get("simulated")) == sim for ln in run.get("size_sweep", [])]
             for kind, sim in (("MEASURED", False), ("SIMULATED", True))}
    return {"rows": rows, "verdicts": verdicts, "size_sweep": {k: v for k, v in sizes.items() if v}}


def _fmt(cell: dict | None) -> str:
    if not cell:
        return "-"
    s = f"{cell['mean']:.2f}"
    if cell["seed_std"]:
        s += f" ± {cell['seed_std']:.2f}"
    if cell["fold_std"] is not None:
        s += f" [folds ± {cell['fold_std']:.2f}]"
    return s + f" ({cell['predictor']})"


def to_frame(result: dict) -> pd.DataFrame:
    """The rows as a flat table (one column per family and statistic): the CSV the report reads."""
    flat = []
    for r in result["rows"]:
        d = {k: r[k] for k in ("dataset", "label", "simulated", "split", "regime", "task", "val_mode", "n_folds",
                               "n_samples")}
        for fam in COLUMNS:
            c = r.get(fam) or {}
            for k in ("predictor", "mean", "seed_std", "fold_std"):
                d[f"{fam}_{'sum_mae' if k == 'mean' else k}"] = c.get(k)
        d["winner"] = r["verdict"]["winner"] or ("tie: " + ", ".join(r["verdict"]["ties"]))
        d["note"] = r["note"]
        flat.append(d)
    return pd.DataFrame(flat)


def to_markdown(result: dict) -> str:
    """Markdown: one table per data kind (MEASURED, SIMULATED: never pooled), then the verdicts per regime."""
    res = result if "verdicts" in result else compare_runs([result])
    lines = ["Sum of MAE over joints [Nm], best converged row of each family (mean ± seed std [folds ± fold std], "
             "predictor); the same samples within a row.", ""]
    head = ["dataset", "split", "regime", "task", "validation"] + list(COLUMNS.values()) + ["note"]
    for kind, sim in (("MEASURED", False), ("SIMULATED", True)):
        rows = [r for r in res["rows"] if r["simulated"] == sim]
        if not rows:
            continue
        lines += [f"### {kind} data", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            val = VAL_LABELS.get(r["val_mode"], r["val_mode"] or "-").replace("validation on ", "")
            if r["n_folds"]:
                val += f", {r['n_folds']} folds"
            cells = [r["dataset"], r["split"], REGIME_LABELS.get(r["regime"] or "", r["regime"]),
                     r["task"].replace("_", " "), val] + [_fmt(r.get(f)) for f in COLUMNS] + [r["note"] or ""]
            lines.append("| " + " | ".join(str(c).replace("|", r"\|") for c in cells) + " |")
        lines.append("")
        for regime, vs in res["verdicts"].get(kind, {}).items():
            lines.append(f"**Verdict, {REGIME_LABELS.get(regime, regime)} ({kind}).** {vs[0]}")
            lines += [f"- {v}" for v in vs[1:]]
            lines.append("")
        size = res.get("size_sweep", {}).get(kind)
        if size:
            lines.append(f"**From how much data does learning win ({kind}; training-size sweep, the same test "
                         "samples at every size, converged rows, crossover = beyond the spread with >= 2 seeds).**")
            lines += [f"- {v}" for v in size]
            lines.append("")
    return "\n".join(lines) + "\n"


def write(result: dict, stem: Path) -> list[Path]:
    """``stem``.csv and ``stem``.md, atomically."""
    from identification.files import atomic_write_text

    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    res = result if "verdicts" in result else compare_runs([result])
    out = []
    for ext, text in ((".csv", to_frame(res).to_csv(index=False)), (".md", to_markdown(res))):
        p = stem.with_suffix(ext)
        atomic_write_text(p, text)
        out.append(p)
    return out


def load_run(out_dir: Path) -> dict:
    """:func:`run_comparison` of a finished run folder (its ``results.json``)."""
    path = Path(out_dir) / "results.json"
    if not path.is_file():
        raise FileNotFoundError(f"{out_dir}: no results.json (not a finished benchmark run folder)")
    try:
        res = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    for key in ("dataset", "aggregate", "run"):
        if key not in res:
            raise ValueError(f"{path}: no {key!r} entry (a results file of an unfinished or older run)")
    agg = pd.DataFrame(res["aggregate"])
    out = run_comparison(res["dataset"], agg, res.get("splits_info"), res["run"]["config"],
                         res["run"].get("base_variant", 1.0))
    out["size_sweep"] = size_lines(res)
    return out


def size_lines(res: dict) -> list[str]:
    """The run's training-size crossovers (:func:`benchmark.size_sweep.crossovers`), one line per split, task and
    learned predictor, the dataset's name first."""
    entry = res.get("size_sweep")
    if not entry:
        return []
    name = res.get("dataset", {}).get("name", "")
    lines = []
    for c in entry.get("crossovers", []):
        lines.append(f"{name} {c['split']}, {c['task'].replace('_', ' ')}: {c['text']}")
    return lines


def cli_main(argv: list[str] | None = None) -> int:
    from benchmark.logs import configure_logging

    configure_logging()
    ap = argparse.ArgumentParser(prog="python -m benchmark compare",
                                 description="One comparison across finished benchmark runs (results.json).")
    ap.add_argument("out_dirs", nargs="+", help="output folders of finished runs")
    ap.add_argument("--out", default=None, help="write compare.csv and compare.md here (default: print only)")
    args = ap.parse_args(argv)
    try:
        runs = [load_run(Path(d)) for d in args.out_dirs]
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    res = compare_runs(runs)
    print(to_markdown(res))
    if args.out:
        for p in write(res, Path(args.out) / "compare"):
            print(f"wrote {p}")
    return 0
