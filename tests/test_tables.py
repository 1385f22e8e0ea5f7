"""Tables from synthetic unit records: status over seeds, training info, marks, ranking, filters, joints, registry."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmark import metrics as metrics_mod
from benchmark import tables as T

SPLIT, TASK = "low_speed_multi_load", "forecast"


def _metrics(n: int, level: float, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    target = rng.normal(0.0, 10.0, size=(200, n))
    pred = target + rng.normal(0.0, level, size=target.shape)
    return metrics_mod.compute_all(pred, target, rng.random(200) > 0.5)


def _training(best: int = 4, epochs: int = 6, converged: bool = True, stop: str = "early_stop") -> dict:
    hist = [{"epoch": e, "train_loss": 1.0 / e, "val_loss": 1.1 / e, "lr": 1e-3, "samples_seen": 1000 * e,
             "time_s": float(e)} for e in range(1, epochs + 1)]
    return {"history": hist, "best_epoch": best, "stop_reason": stop, "converged": converged,
            "initial_val_loss": 2.0}


def rec(predictor: str, seed: int, level: float, n: int = 6, status: str | None = "ok", training: dict | None = None,
        filt: str = "causal", task: str = TASK, failure: str | None = None) -> dict:
    r = {"group": "main", "split": SPLIT, "task": task, "predictor": predictor, "seed": seed, "window": 16,
         "noise_scale": 1.0, "filter": filt, "metrics": _metrics(n, level, seed)}
    if status is not None:
        r["status"] = status
    if training is not None:
        r["training"] = training
    if status == "failed":
        del r["metrics"]
        r["failure"] = failure or "out of memory"
    return r


@pytest.fixture
def records() -> list[dict]:
    out = []
    for s in (0, 1):
        out.append(rec("persistence", s, 1.0))
        out.append(rec("tcn", s, 0.5, training=_training(best=3 + s)))
        # not converged on seed 1 and the lowest error of the table: must never be ranked or bold
        out.append(rec("mc_lstm", s, 0.01, status="not_converged" if s else "ok",
                       training=_training(converged=not s, stop="budget" if s else "early_stop")))
        # failed on seed 1: the row is FAILED, never a number, although seed 0 has metrics
        out.append(rec("cnn_tcn", s, 0.2, status="failed" if s else "ok", training=_training(),
                       failure="loss became NaN at epoch 2" if s else None))
        out.append(rec("tcn", s, 0.6, filt="zero_phase", training=_training()))
    return out


def test_aggregate_status_over_seeds(records):
    agg = T.aggregate(records).set_index(["predictor", "filter"])
    assert agg.loc[("persistence", "causal"), "status"] == "ok"
    assert agg.loc[("mc_lstm", "causal"), "status"] == "not_converged"
    assert agg.loc[("mc_lstm", "causal"), "n_not_converged"] == 1
    failed = agg.loc[("cnn_tcn", "causal")]
    assert failed["status"] == "failed" and failed["n_failed"] == 1
    assert "seed 1: loss became NaN at epoch 2" in failed["failure"]
    assert math.isnan(failed["sum_mae"]) and math.isnan(failed["mae1"])  # no number from the seed that finished
    assert (agg["n_seeds"] == 2).all()
    tcn = agg.loc[("tcn", "causal")]
    assert tcn["best_epoch"] == pytest.approx(3.5) and tcn["samples_seen"] == pytest.approx(3500)
    assert tcn["epochs"] == 6 and tcn["stop_reason"] == "early_stop"
    assert math.isnan(agg.loc[("persistence", "causal"), "best_epoch"])


def test_old_records_without_the_new_fields_are_ok():
    old = [rec("persistence", s, 1.0, status=None) for s in (0, 1)]
    agg = T.aggregate(old)
    assert list(agg["status"]) == ["ok"] and "best_epoch" not in agg
    df = T.paper_table(agg, SPLIT, TASK, 16, 1.0, with_paper=False)
    assert list(df["status"]) == ["ok"] and list(df["rank"]) == ["1"] and "best epoch" not in df
    assert T.record_status({"metrics": {}, "training": {"converged": False}}) == "not_converged"
    assert T.record_status({"split": "s"}) == "failed"
    with pytest.raises(ValueError, match="unknown status 'weird'"):
        T.record_status({"status": "weird"})


def test_paper_table_marks_and_never_ranks_unconverged_or_failed(records):
    agg = T.aggregate(records)
    df = T.paper_table(agg, SPLIT, TASK, 16, 1.0, default_filter="causal", with_paper=False)
    by = df.set_index("predictor")
    nc = by.loc["mc_lstm" + T.NOT_CONVERGED_MARK]
    assert nc["status"] == "not converged" and nc["rank"] == "-" and "budget" in nc["note"]
    fl = by.loc["cnn_tcn"]
    assert fl["status"] == "FAILED" and fl["Σ MAE [Nm]"] == "FAILED" and fl["note"].endswith("epoch 2")
    metric_cells = [fl[h] for _, _, h in T.display_columns(6)] + [fl["best epoch"], fl["samples seen"]]
    assert not any(any(ch.isdigit() for ch in c) for c in metric_cells)
    ranked = df[df["rank"] != "-"]
    assert set(ranked["status"]) == {"ok"} and list(ranked["rank"]) == [str(k) for k in range(1, len(ranked) + 1)]
    assert ranked.iloc[0]["predictor"] == "tcn"  # the best converged one, not the lower not-converged mc_lstm
    best = df.attrs["best"]
    assert best and all(df.iloc[i]["status"] == "ok" for i in best.values())
    assert list(df["status"]).index("not converged") > max(i for i, s in enumerate(df["status"]) if s == "ok")
    notes = T.table_notes(df)
    assert any(n.startswith(T.NOT_CONVERGED_MARK) and "mc_lstm" in n for n in notes)
    assert any(n.startswith("FAILED") and "cnn_tcn" in n and "NaN" in n for n in notes)
    assert T.NOT_CONVERGED_MARK in T.caption_with_notes("Table III", df)
    # the footnotes survive a CSV round trip (the report reads the CSV)
    back = pd.read_csv(pd.io.common.StringIO(df.to_csv(index=False)), dtype=str, keep_default_na=False)
    assert T.table_notes(back, "causal") == notes


def test_best_row_is_converged(records):
    agg = T.aggregate(records)
    assert T.best_row(agg, SPLIT, TASK)["predictor"] == "tcn"
    assert T.best_row(agg, SPLIT, "inverse_dynamics") is None


def test_rows_with_another_filter_are_labelled(records):
    agg = T.aggregate(records)
    df = T.paper_table(agg, SPLIT, TASK, 16, 1.0, default_filter="causal", with_paper=False)
    assert "tcn [zero-phase]" in set(df["predictor"]) and "tcn" in set(df["predictor"])
    assert any("[zero-phase]" in n and "causal" in n for n in T.table_notes(df))
    zp_row = df.set_index("predictor").loc["tcn [zero-phase]"]
    assert zp_row["rank"] == "-" and zp_row["note"] == "other filter: not ranked"  # look-ahead: other information
    assert int(df.index[df["predictor"] == "tcn [zero-phase]"][0]) not in df.attrs["best"].values()
    both = T.paper_table(agg, SPLIT, TASK, 16, 1.0, default_filter="causal", with_paper=False,
                         rank_other_filters=True)
    assert both.set_index("predictor").loc["tcn [zero-phase]", "rank"] != "-"
    assert T.best_row(agg, SPLIT, TASK, filter="zero_phase")["predictor"] == "tcn"
    zp = T.paper_table(agg, SPLIT, TASK, 16, 1.0, default_filter="zero_phase", with_paper=False)
    assert "persistence [causal]" in set(zp["predictor"]) and "tcn [zero-phase]" not in set(zp["predictor"])


def test_seven_joints_from_the_metrics():
    recs = [rec(p, s, lvl, n=7, task="forecast_planned") for s in (0, 1) for p, lvl in (("persistence", 1.0),
                                                                                         ("tcn", 0.5))]
    agg = T.aggregate(recs)
    assert int(agg["n_joints"].iloc[0]) == 7 and "mae7" in agg and "mae8" not in agg
    floor = metrics_mod.compute(np.zeros((5, 7)), np.ones((5, 7))).to_dict()
    df = T.paper_table(agg, SPLIT, "forecast_planned", 16, 1.0, noise_floor=floor)
    assert "MAE J7 [Nm]" in df and "Err J7 [%]" in df and "MAE J8 [Nm]" not in df
    assert not df["predictor"].str.contains("paper").any()  # the paper's 6-joint values are not a 7-joint row
    assert df.iloc[-1]["predictor"].startswith("noise floor") and df.iloc[-1]["MAE J7 [Nm]"].startswith("1.00")
    # the paper rows appear for a 6-joint forecast table
    six = T.aggregate([rec("persistence", s, 1.0) for s in (0, 1)])
    assert T.paper_table(six, SPLIT, TASK, 16, 1.0)["predictor"].str.contains("REAL CURA6").any()


def test_a_new_metric_is_one_registry_entry(records, monkeypatch):
    metrics = dict(T.METRICS)
    metrics["max_err"] = T.MetricSpec(lambda m: max(m["mae"]), "max MAE [Nm]", digits=2)
    monkeypatch.setattr(T, "METRICS", metrics)
    agg = T.aggregate(records)
    assert {"max_err", "max_err_std"} <= set(agg.columns)
    df = T.paper_table(agg, SPLIT, TASK, 16, 1.0, with_paper=False)
    assert "max MAE [Nm]" in df and df.set_index("predictor").loc["cnn_tcn", "max MAE [Nm]"] == "-"


def test_markdown_and_latex_bold_the_best_converged_cell(records, tmp_path):
    records[0]["failure"] = None
    agg = T.aggregate(records)
    df = T.paper_table(agg, SPLIT, TASK, 16, 1.0, with_paper=False)
    md = T.to_markdown(df)
    assert "**" in md and f"mc_lstm{T.NOT_CONVERGED_MARK} |" in md
    nc_line = next(ln for ln in md.splitlines() if ln.startswith(f"| mc_lstm{T.NOT_CONVERGED_MARK}"))
    assert "**" not in nc_line
    tex = T.to_latex(df, "Table III: a_b & c")
    assert r"\textbf{" in tex and r"a\_b \& c" in tex and r"$^\dagger$" in tex
    paths = T.write_table(df, tmp_path / "t", "Caption")
    assert [p.suffix for p in paths] == [".csv", ".md", ".tex"]
    assert "not converged, so not ranked" in (tmp_path / "t.md").read_text()


# --- test parts and folds -------------------------------------------------------------------------------------------
def _fold_rec(split: str, predictor: str, seed: int, level: float, status: str = "ok") -> dict:
    r = rec(predictor, seed, level, status=status)
    r["split"] = split
    return r


def test_expand_parts_gives_one_record_per_part():
    r = rec("arx", 0, 1.0)
    r["split"] = "transfer"
    r["test_parts"] = {"motion_transfer": _metrics(6, 1.0, 1), "load_transfer": _metrics(6, 3.0, 2)}
    out = T.expand_parts([r, rec("persistence", 0, 1.0)])
    assert [x["split"] for x in out] == ["motion_transfer", "load_transfer", SPLIT]
    assert out[1]["metrics"] == r["test_parts"]["load_transfer"] and out[1]["unit_split"] == "transfer"
    assert "test_parts" not in out[0]
    failed = rec("cnn_tcn", 0, 1.0, status="failed")
    failed["split"] = "transfer"
    out = T.expand_failed_parts([failed], {"transfer": ["motion_transfer", "load_transfer"]})
    assert [x["split"] for x in out] == ["motion_transfer", "load_transfer"]
    assert all(T.record_status(x) == "failed" for x in out)


def test_fold_aggregate_known_answer():
    """Three folds, two seeds each: the pooled mean is the mean of the fold means, the seed spread the mean of the
    per-fold seed std, the fold spread the std of the fold means (computed here independently)."""
    recs = [_fold_rec(f"iid~fold{f}", "arx", s, 0.5 * f + 0.1 * s) for f in (1, 2, 3) for s in (0, 1)]
    recs += [_fold_rec("other", "arx", 0, 1.0)]
    by_fold = T.aggregate(recs)
    pooled = T.fold_aggregate(by_fold)
    assert set(pooled["split"]) == {"iid", "other"}
    row = pooled[pooled["split"] == "iid"].iloc[0]
    sums = {f: [r["metrics"]["all"]["sum_mae"] for r in recs if r["split"] == f"iid~fold{f}"] for f in (1, 2, 3)}
    means = [np.mean(v) for v in sums.values()]
    assert row["sum_mae"] == pytest.approx(np.mean(means))
    assert row["sum_mae_fold_std"] == pytest.approx(np.std(means, ddof=1))
    assert row["sum_mae_std"] == pytest.approx(np.mean([np.std(v, ddof=1) for v in sums.values()]))
    assert row["n_folds"] == 3 and row["folds"] == "1,2,3" and row["status"] == "ok"
    other = pooled[pooled["split"] == "other"].iloc[0]
    assert other["sum_mae"] == pytest.approx(by_fold[by_fold["split"] == "other"].iloc[0]["sum_mae"])
    df = T.paper_table(pooled, "iid", TASK, 16, 1.0)
    assert "folds" in df.columns and df.iloc[0]["folds"] == "3"
    cell = df.iloc[0][T.rank_header(6)]
    assert "[folds ± " in cell and cell.startswith(f"{row['sum_mae']:.2f}")
    assert any("rotating test folds" in n for n in T.table_notes(df))


def test_fold_aggregate_failed_or_unconverged_fold():
    recs = [_fold_rec(f"iid~fold{f}", "tcn", 0, 0.5) for f in (1, 2)]
    recs.append(_fold_rec("iid~fold3", "tcn", 0, 0.5, status="failed"))
    recs += [_fold_rec(f"iid~fold{f}", "mc_lstm", 0, 0.1, status="not_converged" if f == 2 else "ok")
             for f in (1, 2, 3)]
    pooled = T.fold_aggregate(T.aggregate(recs))
    tcn = pooled[pooled["predictor"] == "tcn"].iloc[0]
    assert tcn["status"] == "failed" and "fold 3" in tcn["failure"] and math.isnan(tcn.get("sum_mae", math.nan))
    mc = pooled[pooled["predictor"] == "mc_lstm"].iloc[0]
    assert mc["status"] == "not_converged"
    assert T.best_row(pooled, "iid", TASK) is None  # neither may be ranked
