"""The cross-dataset comparison: family columns, converged-only cells, verdicts, MEASURED and SIMULATED apart."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from benchmark import compare as C

CFG = {"tasks": ["forecast", "inverse_dynamics"], "window": 16, "twin": {"noise_scale": 1.0},
       "accel_filter": {"forecast": "causal", "inverse_dynamics": "zero_phase"}}


def _row(split, task, predictor, mean, std=0.0, status="ok", filt=None, fold_std=None, n_folds=None):
    r = {"split": split, "task": task, "predictor": predictor, "window": 16, "noise_scale": 1.0,
         "filter": filt or CFG["accel_filter"][task], "status": status, "n_seeds": 3, "sum_mae": mean,
         "sum_mae_std": std, "n_samples": 1000}
    if fold_std is not None:
        r["sum_mae_fold_std"], r["n_folds"] = fold_std, n_folds
    return r


def _agg():
    rows = [
        _row("iid", "forecast", "persistence", 5.0, fold_std=0.1, n_folds=3),
        _row("iid", "forecast", "arx_inc", 4.0, fold_std=0.1, n_folds=3),
        _row("iid", "forecast", "rigid_body_lmi", 9.0, fold_std=0.5, n_folds=3),
        _row("iid", "forecast", "classical_persistence", 6.0, fold_std=0.2, n_folds=3),
        _row("iid", "forecast", "cnn_tcn_inc", 3.0, 0.05, fold_std=0.1, n_folds=3),
        # lower than every converged row, but not converged: never a cell, only a note
        _row("iid", "forecast", "mc_lstm", 1.0, status="not_converged", fold_std=0.1, n_folds=3),
        # another filter than the task's default: other information, never in the comparison
        _row("iid", "forecast", "tcn", 0.5, filt="zero_phase"),
        _row("iid", "inverse_dynamics", "arx", 40.0),
        _row("iid", "inverse_dynamics", "cubic_friction", 10.0),
        _row("iid", "inverse_dynamics", "gp_residual", 9.95, 0.01),
        _row("iid", "inverse_dynamics", "cnn_tcn", 30.0, 1.0),
        _row("iid", "inverse_dynamics", "hybrid", np.nan, status="failed"),
    ]
    return pd.DataFrame(rows)


INFO = {"iid": {"regime": "in_distribution", "val_mode": "clip", "val_label": "", "n_folds": 3}}


def test_families():
    assert C.family("persistence") == "persistence"
    assert C.family("arx_inc") == "arx"
    assert C.family("cubic_friction") == "classical" and C.family("classical_persistence") == "classical"
    assert C.family("hybrid_inc") == "semi_parametric" and C.family("rff_residual") == "semi_parametric"
    assert C.family("cnn_tcn_opt") == "network" and C.family("mc_lstm_inc") == "network"
    assert C.family("something_new") == "other"


def test_run_comparison_cells_are_best_converged_of_each_family():
    res = C.run_comparison({"name": "ur10e", "label": "MEASURED data", "simulated": False}, _agg(), INFO, CFG)
    fc, idyn = res["rows"]
    assert fc["task"] == "forecast" and idyn["task"] == "inverse_dynamics"
    assert fc["network"]["predictor"] == "cnn_tcn_inc" and fc["network"]["mean"] == 3.0
    assert fc["network"]["seed_std"] == 0.05 and fc["network"]["fold_std"] == 0.1
    assert fc["classical"]["predictor"] == "classical_persistence"
    assert fc["semi_parametric"] is None
    assert "mc_lstm" in fc["note"] and "tcn" not in fc["note"].replace("cnn_tcn", "")
    assert fc["verdict"]["winner"] == "network"
    assert idyn["persistence"] is None and idyn["semi_parametric"]["predictor"] == "gp_residual"
    assert "failed: hybrid" in idyn["note"]
    # 9.95 +- 0.01 vs 10.0 +- 0: the difference (0.05) is beyond the spread but under the 1 % margin: a tie
    assert idyn["verdict"]["winner"] is None and set(idyn["verdict"]["ties"]) == {"semi_parametric", "classical"}


def test_verdict_needs_the_spread():
    row = {f: None for f in C.COLUMNS}
    row["arx"] = {"predictor": "arx", "mean": 4.0, "seed_std": 0.0, "fold_std": 0.3}
    row["network"] = {"predictor": "tcn", "mean": 3.6, "seed_std": 0.0, "fold_std": 0.3}
    assert C.row_verdict(row)["winner"] is None  # 0.4 < 0.3 + 0.3
    row["network"]["mean"] = 3.0
    assert C.row_verdict(row)["winner"] == "network"


def test_measured_and_simulated_are_never_pooled(tmp_path):
    agg = _agg()
    real = C.run_comparison({"name": "ur10e", "label": "MEASURED data", "simulated": False}, agg, INFO, CFG)
    twin = C.run_comparison({"name": "twin", "label": "SIMULATED data", "simulated": True}, agg, INFO, CFG)
    both = C.compare_runs([real, twin])
    assert set(both["verdicts"]) == {"MEASURED", "SIMULATED"}
    for kind, name in (("MEASURED", "ur10e"), ("SIMULATED", "twin")):
        lines = both["verdicts"][kind]["in_distribution"]
        assert all(name in line for line in lines[1:])
    md = C.to_markdown(both)
    measured, simulated = md.split("### SIMULATED data")
    assert "| ur10e |" in measured and "| twin |" not in measured
    assert "| twin |" in simulated and "| ur10e |" not in simulated
    paths = C.write(both, tmp_path / "compare")
    df = pd.read_csv(paths[0])
    assert len(df) == 4 and set(df["simulated"]) == {True, False}
    assert df.loc[(df["dataset"] == "ur10e") & (df["task"] == "forecast"), "network_sum_mae"].item() == 3.0


def test_cli_reads_run_folders(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    res = {"dataset": {"name": "ur10e", "label": "MEASURED data", "simulated": False},
           "aggregate": _agg().to_dict(orient="records"), "splits_info": INFO, "run": {"config": CFG}}
    (out / "results.json").write_text(json.dumps(res, default=float))
    assert C.cli_main([str(out), "--out", str(tmp_path / "cmp")]) == 0
    text = capsys.readouterr().out
    assert "Verdict, in-distribution (MEASURED)" in text and "cnn_tcn_inc" in text
    assert (tmp_path / "cmp" / "compare.md").is_file()
    assert C.cli_main([str(tmp_path / "missing")]) == 2
    with pytest.raises(FileNotFoundError):
        C.load_run(tmp_path / "missing")
