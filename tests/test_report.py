"""The PDF report from a synthetic results folder: a 7-joint arm, a failed unit, a not-converged unit, long lines.

Every page's text must lie inside its page. Checked for every text artist of every page through its matplotlib
window extent (no extra tool needed), and, when poppler's ``pdftotext`` is installed, once more on the written PDF
from the word boxes it extracts per page.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from benchmark import metrics as metrics_mod  # noqa: E402
from benchmark import tables as tables_mod  # noqa: E402
from reports import build as build_mod  # noqa: E402

N_JOINTS = 7
SPLITS = ("low_speed_multi_load", "multi_speed_low_load", "multi_speed_high_load")
TASKS = ("forecast", "forecast_planned", "inverse_dynamics")
FILTERS = {"forecast": "causal", "forecast_planned": "causal", "inverse_dynamics": "zero_phase"}
NETWORKS = ("tcn", "cnn_tcn", "mc_lstm")
CLASSICAL = {"forecast": ("persistence", "rigid_body_lmi"), "forecast_planned": ("persistence", "rigid_body_lmi"),
             "inverse_dynamics": ("rigid_body_lmi", "cubic_friction")}
SEEDS = (0, 1)
FAIL_REASON = ("RuntimeError: the training loss became NaN at epoch 3 after the learning rate warm-up; the unit was "
               "abandoned and no prediction was made (this reason is deliberately long enough to need wrapping)")
LONG_WORD = "x" * 260


def _metrics(rng: np.random.Generator, scale: float) -> dict:
    target = rng.normal(0.0, 20.0, size=(400, N_JOINTS))
    pred = target + rng.normal(0.0, scale, size=target.shape)
    moving = rng.random(400) > 0.3
    return metrics_mod.compute_all(pred, target, moving)


def _training(rng: np.random.Generator, converged: bool, epochs: int = 12) -> dict:
    hist, loss = [], 1.0
    for e in range(1, epochs + 1):
        loss *= float(rng.uniform(0.7, 1.02))
        hist.append({"epoch": e, "train_loss": loss * 0.9, "val_loss": loss, "lr": 1e-3, "samples_seen": 2048 * e,
                     "time_s": 0.5 * e})
    best = min(hist, key=lambda h: h["val_loss"])["epoch"]
    return {"history": hist, "best_epoch": best, "stop_reason": "early_stop" if converged else "budget",
            "converged": converged, "initial_val_loss": 1.3}


def synthetic_records(rng: np.random.Generator) -> list[dict]:
    """Units of every split x task x predictor x seed (plus a zero-phase TCN, a window-sweep unit, one failed
    unit, one not-converged unit and one with a non-finite loss)."""
    recs = []
    for split in SPLITS:
        for task in TASKS:
            names = [(p, FILTERS[task]) for p in CLASSICAL[task] + NETWORKS]
            if task == "forecast":
                names.append(("tcn", "zero_phase"))
            for k, (pred, filt) in enumerate(names):
                for seed in SEEDS:
                    rec = {"group": "main", "split": split, "task": task, "predictor": pred, "seed": seed,
                           "window": 16, "noise_scale": 1.0, "filter": filt, "simulated": True,
                           "metrics": _metrics(rng, 0.5 + 0.3 * k), "fit_s": 1.0, "predict_s": 0.1,
                           "status": "ok"}
                    if pred in NETWORKS or filt == "zero_phase":
                        rec["training"] = _training(rng, True)
                    recs.append(rec)
    first = [r for r in recs if r["split"] == SPLITS[0] and r["task"] == "forecast"]
    failed = next(r for r in first if r["predictor"] == "cnn_tcn" and r["seed"] == 1)
    failed.update(status="failed", failure=FAIL_REASON)
    del failed["metrics"]
    # the not-converged unit is given the lowest error of its table: it must still not be ranked
    nc = next(r for r in first if r["predictor"] == "mc_lstm" and r["seed"] == 1)
    nc.update(status="not_converged", training=_training(rng, False, epochs=30), metrics=_metrics(rng, 0.01))
    nonfinite = next(r for r in recs if r["split"] == SPLITS[1] and r["task"] == "inverse_dynamics"
                     and r["predictor"] == "tcn" and r["seed"] == 0)
    tr = _training(rng, False, epochs=3)
    tr["history"][-1]["val_loss"] = float("nan")
    tr["history"][-1]["train_loss"] = float("inf")
    nonfinite.update(status="failed", failure="non-finite loss", training=dict(tr, stop_reason="non_finite"))
    del nonfinite["metrics"]
    recs.append({"group": "window_sweep", "split": SPLITS[0], "task": "forecast", "predictor": "tcn", "seed": 0,
                 "window": 8, "noise_scale": 1.0, "filter": "causal", "simulated": True, "status": "ok",
                 "metrics": _metrics(rng, 1.0), "training": _training(rng, True)})
    return recs


def make_results(out: Path, simulated: bool = True) -> dict:
    """A results folder like a finished run's: results.json and the tables it names."""
    rng = np.random.default_rng(7)
    recs = synthetic_records(rng)
    main = [r for r in recs if r["group"] == "main"]
    agg = tables_mod.aggregate(main)
    floor = metrics_mod.compute(rng.normal(0, 1, (100, N_JOINTS)), rng.normal(0, 1, (100, N_JOINTS))).to_dict()
    tabs = []
    for split in SPLITS:
        for task in TASKS:
            df = tables_mod.paper_table(agg, split, task, 16, 1.0, noise_floor=floor, with_paper=simulated,
                                        default_filter=FILTERS[task])
            stem = out / "tables" / f"table_{split}_{task}"
            caption = (f"Table for {split}, {task} task, window 16, {FILTERS[task]} acceleration filter — "
                       + ("SIMULATED data (CURA6 twin)" if simulated else "MEASURED data"))
            tables_mod.write_table(df, stem, caption)
            tabs.append({"csv": str(stem.with_suffix(".csv").relative_to(out)), "caption": caption, "split": split,
                         "task": task})
    t = np.arange(120) / 24.0
    meas = rng.normal(0, 10, (120, N_JOINTS))
    res = {
        "records": recs,
        "aggregate": agg.to_dict(orient="records"),
        "tables": tabs,
        "noise_floor": {f"{s}@1": floor for s in SPLITS},
        "summary": ["A short first paragraph.",
                    "A very long verdict paragraph that keeps going " * 30,
                    "A paragraph with an unbreakable token " + LONG_WORD + " inside it.",
                    "Line one of a paragraph\nwith an explicit second line."],
        "twin_summary": "\n".join(["=" * 240, "a long preformatted line " + "j1 12.3 " * 40,
                                   "    an indented long line " + "0.123 " * 60] * 3),
        "sweeps": [{"kind": "window_sweep", "split": SPLITS[0], "task": "forecast", "predictors": ["tcn"],
                    "seeds": [0], "window": 16, "noise_scale": 1.0}],
        "comparisons": [{"split": SPLITS[0], "task": "forecast", "predictors": ["persistence", "tcn", "mc_lstm"]}],
        "traces": [{"t": t.tolist(), "measured": meas.tolist(), "predictions": {"tcn": (meas + 1).tolist()},
                    "title": "low_speed_multi_load, forecast: first test clip, seed 0 " + "(long title) " * 12}],
        "identification": {"title": "Identification on the twin's excitation run (SIMULATED)",
                           "text": "model  " + "  ".join(f"J{j + 1} %max" for j in range(N_JOINTS)) + " " * 5
                                   + "a very long identification line " * 10,
                           "validation": {"LMI": {"rmse": [1.0] * N_JOINTS, "rel_rmse_pct": [5.0] * N_JOINTS}}},
        "run": {"profile": "synthetic", "dataset": "twin" if simulated else "ur10e", "simulated": simulated,
                "config": {"twin": {"noise_scale": 1.0}}, "config_hash": "0" * 64, "seeds": list(SEEDS),
                "window": 16, "filters": FILTERS, "started": "2025-01-01 00:00:00 UTC", "machine": "test " * 40,
                "versions": "numpy x, torch y " * 20, "stage_times": {"predictors": 12.0}, "wall_s": 12.0,
                "units_total": len(recs), "units_cached": 0, "units_compute_s": 11.0},
    }
    (out / "results.json").write_text(json.dumps(res))
    return res


def _page_texts(fig: plt.Figure) -> list[str]:
    return [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, dict, list[list[str]], list[str]]:
    """The synthetic folder (with its PDF), its results, the text of every page, every text that runs off a page."""
    out = tmp_path_factory.mktemp("report")
    res = make_results(out)
    texts: list[list[str]] = []
    problems: list[str] = []

    def inspect(k: int, fig: plt.Figure) -> None:
        problems.extend(f"page {k}: {p}" for p in build_mod.text_overflow(fig))
        texts.append(_page_texts(fig))

    build_mod.build(out, on_page=inspect)
    return out, res, texts, problems


def test_no_text_runs_off_any_page(report):
    _, _, texts, problems = report
    assert len(texts) > 10
    assert not problems, "\n".join(problems)


def test_first_page_holds_the_headline_and_the_verdict(report):
    _, res, texts, _ = report
    first = "\n".join(texts[0])
    assert "SIMULATED data (CURA6 twin)" in first
    assert "Verdict" in first and "A short first paragraph." in first
    assert "III: Low-speed," in first and "multi-load" in first and "inverse dynamics" in first
    assert "FAILED" in first and tables_mod.NOT_CONVERGED_MARK in first
    assert "*" in first  # the best converged predictor of each column
    assert "six-joint" not in " ".join(" ".join(p) for p in texts)
    # the unbreakable token was broken, not clipped: all of its characters are on the pages
    assert sum(t.count("x" * 20) for page in texts for t in page) >= 1
    assert sum(len(m) for page in texts for t in page for m in re.findall("x{10,}", t)) >= len(LONG_WORD)


def test_headline_never_marks_a_not_converged_or_failed_row(report):
    _, res, _, _ = report
    agg = tables_mod.aggregate(build_mod.main_records(res))
    grid, _ = build_mod.headline_grid(res, agg)
    col = 1 + [h.split("\n")[0] for h in grid.header[1:]].index("III: Low-speed, multi-load")
    cells = {row[0]: row[col] for row in grid.rows}
    assert cells["mc_lstm"].endswith(tables_mod.NOT_CONVERGED_MARK)  # lowest error, not converged: not starred
    assert cells["cnn_tcn"] == "FAILED"
    starred = [name for name, c in cells.items() if c.endswith("*")]
    assert len(starred) == 1 and starred[0] not in ("mc_lstm", "cnn_tcn") and "[" not in starred[0]
    assert "tcn [zero-phase]" in cells


def test_failed_units_page_lists_the_reasons(report):
    _, _, texts, _ = report
    pages = [p for p in texts if any(t.startswith("Failed units (2)") for t in p)]
    assert pages, "no failed-units page"
    joined = " ".join(" ".join(p) for p in pages)
    assert "non-finite loss" in joined and "RuntimeError" in joined and "wrapping)" in joined


def test_learning_curve_page_per_split_and_task(report):
    _, res, texts, _ = report
    titles = [t for page in texts for t in page if t.startswith("Learning curves: ")]
    assert len(titles) == len(SPLITS) * len(TASKS)
    groups = build_mod.learning_curve_groups(res, SPLITS[0], "forecast")
    assert list(groups)[:2] == ["cnn_tcn", "mc_lstm"] and "tcn [zero-phase]" in groups and "tcn, window 8" in groups
    (fig,) = build_mod.figures.learning_curves(groups, "Learning curves", True)
    panels = {ax.get_title(): ax for ax in fig.axes}
    mc = next(ax for title, ax in panels.items() if title.startswith("mc_lstm"))
    assert mc.get_yscale() == "log" and mc.get_xlabel() == "samples seen"
    assert any("NOT CONVERGED" in ln.get_label() for ln in mc.get_lines())
    assert any(ln.get_linestyle() == "--" for ln in mc.get_lines())
    assert any(ln.get_marker() == "*" for ln in mc.get_lines())  # the best epoch
    assert not build_mod.text_overflow(fig)
    plt.close(fig)


def _pdftotext_pages(pdf: Path) -> list[dict]:
    html = subprocess.run(["pdftotext", "-bbox", str(pdf), "-"], check=True, capture_output=True, text=True).stdout
    pages = []
    for m in re.finditer(r'<page width="([\d.]+)" height="([\d.]+)">(.*?)</page>', html, re.S):
        words = [tuple(float(v) for v in w[:4]) + (w[4],) for w in re.findall(
            r'<word xMin="([\d.-]+)" yMin="([\d.-]+)" xMax="([\d.-]+)" yMax="([\d.-]+)">(.*?)</word>', m.group(3))]
        pages.append({"width": float(m.group(1)), "height": float(m.group(2)), "words": words})
    return pages


def test_pdf_is_written_and_every_word_lies_inside_its_page(report):
    out, _, texts, _ = report
    pdf = out / "benchmark.pdf"
    assert pdf.exists() and pdf.stat().st_size > 10_000
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) not installed; the matplotlib extent check covers the layout")
    pages = _pdftotext_pages(pdf)
    assert len(pages) == len(texts)
    bad = [f"page {k}: {w[4]!r} at x {w[0]:.0f}..{w[2]:.0f}, y {w[1]:.0f}..{w[3]:.0f}"
           for k, p in enumerate(pages, start=1) for w in p["words"]
           if w[0] < -0.5 or w[1] < -0.5 or w[2] > p["width"] + 0.5 or w[3] > p["height"] + 0.5]
    assert not bad, "\n".join(bad[:20])
    first = subprocess.run(["pdftotext", "-layout", "-f", "1", "-l", "1", str(pdf), "-"], check=True,
                           capture_output=True, text=True).stdout
    assert "SIMULATED data (CURA6 twin)" in first and "Verdict" in first


def test_measured_data_is_labelled_measured(tmp_path):
    res = make_results(tmp_path, simulated=False)
    fig = next(build_mod.iter_pages(tmp_path, res))
    text = " ".join(_page_texts(fig))
    plt.close(fig)
    assert "MEASURED data (ur10e)" in text and "SIMULATED" not in text


def test_long_text_continues_and_wide_tables_split():
    flow = build_mod.PageFlow("A page with too much text", footer="SIMULATED data (CURA6 twin)")
    flow.text("\n".join(f"line {k} " + "word " * 60 for k in range(120)), 9)
    header = [f"column {c} [unit]" for c in range(60)]
    rows = [[f"{r * c:.3f} ± 0.001" for c in range(60)] for r in range(80)]
    flow.table(build_mod.Grid(header=header, rows=rows, repeat=1))
    assert len(flow.pages) > 4
    titles = [" ".join(_page_texts(f)) for f in flow.pages]
    assert all("(continued)" in t for t in titles[1:])
    assert any("part 2 of" in t for t in titles)
    for f in flow.pages:
        assert not build_mod.text_overflow(f)
        plt.close(f)


def test_wrap_text_measures_proportional_text():
    width = 300.0
    for size in (7.0, 9.0, 12.0):
        lines = build_mod.wrap_text("WWWW MMMM 0000 " * 40 + LONG_WORD, width, size, "sans-serif", "bold")
        assert all(build_mod.figures.text_width(ln, size, "sans-serif", "bold") <= width for ln in lines)
        mono = build_mod.wrap_text("0123456789 " * 40, width, size, "monospace")
        assert all(len(ln) * build_mod.char_em() * size <= width for ln in mono)
