"""The PDF report from a synthetic results folder: a 7-joint arm, a failed unit, a not-converged unit, long lines.

The headline (figure, table in family order, one verdict line per split and task), Tables III-V in the paper's
form, the page budget and what goes to the appendix. Every page's text, in both PDFs, must lie inside its page and
no text may be set below 7 pt. Checked for every text artist of every page through its matplotlib
window extent (no extra tool needed), and, when poppler's ``pdftotext`` is installed, once more on the written PDF
from the word boxes it extracts per page.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from collections import defaultdict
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
from reports import headline as headline_mod  # noqa: E402
from reports import paper_tables, typeset  # noqa: E402
from tests.conftest import require  # noqa: E402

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


def _small_fonts(fig: plt.Figure) -> list[str]:
    """Visible, non-empty texts of a page set below 7 pt (tick labels of ticks not drawn are empty)."""
    return [f"{t.get_text()[:40]!r} at {t.get_fontsize():g} pt" for t in fig.findobj(Text)
            if t.get_visible() and t.get_text().strip() and t.get_fontsize() < build_mod.MIN_FONT - 1e-9]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> dict:
    """The synthetic folder (with its PDFs), its results, per document the text of every page and the axes count of
    every page, every text that runs off a page and every font below 7 pt."""
    out = tmp_path_factory.mktemp("report")
    res = make_results(out)
    rep: dict = {"out": out, "res": res, "texts": defaultdict(list), "axes": defaultdict(list), "problems": [],
                 "small": [], "figs": {}}

    def inspect(doc: str, k: int, fig: plt.Figure) -> None:
        rep["problems"].extend(f"{doc} page {k}: {p}" for p in build_mod.text_overflow(fig))
        rep["small"].extend(f"{doc} page {k}: {p}" for p in _small_fonts(fig))
        rep["texts"][doc].append(_page_texts(fig))
        rep["axes"][doc].append(len([ax for ax in fig.axes if ax.get_visible()]))

    build_mod.build(out, on_page=inspect, html=False)
    return rep


def test_no_text_runs_off_any_page_and_no_font_below_7pt(report):
    assert len(report["texts"]["benchmark.pdf"]) > 8 and len(report["texts"]["appendix.pdf"]) > 10
    assert not report["problems"], "\n".join(report["problems"])
    assert not report["small"], "\n".join(report["small"][:20])


def test_page_budget_and_what_goes_to_the_appendix(report):
    main, app = report["texts"]["benchmark.pdf"], report["texts"]["appendix.pdf"]
    assert len(main) <= 20
    titles_main = {page[0] for page in main if page}
    joined_app = " ".join(t for page in app for t in page)
    assert not any(t.startswith("Learning curves") for page in main for t in page)
    assert "Learning curves: III: Low-speed, multi-load, forecast" in joined_app
    assert any(t.startswith("ROC") for page in app for t in page) or "detection" not in report["res"]
    assert any(t.startswith("Moving and resting samples") for t in titles_main)
    # the wide every-metric tables: appendix only
    assert any(t.startswith("Table for low_speed_multi_load, forecast task") for page in app for t in page)
    assert not any(t.startswith("Table for ") for page in main for t in page)


def test_first_page_is_the_headline_figure(report):
    first = report["texts"]["benchmark.pdf"][0]
    joined = "\n".join(first)
    assert "SIMULATED data (CURA6 twin)" in joined
    assert report["axes"]["benchmark.pdf"][0] == len(SPLITS) * len(TASKS)  # one panel per split and task
    flat = " ".join(t.replace("\n", " ") for t in first)
    for title in ("III: Low-speed, multi-load", "IV: Multi-speed, low-load", "V: Multi-speed, high-load"):
        assert title in flat  # the whole title, wrapped at spaces only
    assert "FAILED" in flat and "not converged (hollow)" in flat and "noise floor" in flat and "persistence" in flat


def test_headline_table_and_verdict_on_page_two(report):
    second = " ".join(t.replace("\n", " ") for t in report["texts"]["benchmark.pdf"][1])
    assert "Verdict" in second and "family" in second and "III: Low-speed, multi-load" in second
    assert "FAILED" in second and tables_mod.NOT_CONVERGED_MARK in second
    assert "noise floor (measured vs noise-free τ)" in second


def test_headline_rows_in_family_order_and_marks(report):
    res = report["res"]
    h = headline_mod.build_headline(res, tables_mod.aggregate(build_mod.main_records(res)))
    fams = [headline_mod.FAMILIES.index(headline_mod.family_of(n)) for n in h.names]
    assert fams == sorted(fams)
    for f in set(fams):  # within a family, by name
        names = [n for n, k in zip(h.names, fams) if k == f]
        assert names == sorted(names)
    col = (SPLITS[0], "forecast")
    pts = h.column(col)
    assert pts["mc_lstm"].status == "not_converged" and not pts["mc_lstm"].best  # lowest error, not converged
    assert pts["cnn_tcn"].status == "failed" and not math.isfinite(pts["cnn_tcn"].mean)
    assert "tcn [zero-phase]" in pts and not pts["tcn [zero-phase]"].ranked
    for c in h.columns:
        best = [n for n, p in h.column(c).items() if p.best]
        assert len(best) <= 1
        if best:  # the minimum over converged default-filter rows: an oracle over the points themselves
            ranked = [p.mean for p in h.column(c).values() if p.ranked]
            assert h.column(c)[best[0]].mean == min(ranked) and h.column(c)[best[0]].status == "ok"
    table = headline_mod.headline_table(h)
    texts = {(r[1].text): r for r in table.rows}
    k = 2 + h.columns.index(col)
    assert texts["cnn_tcn"][k].text == "FAILED" and texts["mc_lstm"][k].text.endswith(tables_mod.NOT_CONVERGED_MARK)
    assert not texts["mc_lstm"][k].bold and sum(r[k].bold for r in table.rows) == 1
    assert [t for t, _ in table.header[0][2:]] == [h.titles[s] for s in SPLITS]


def test_verdict_one_line_per_split_and_task(report):
    res = report["res"]
    h = headline_mod.build_headline(res, tables_mod.aggregate(build_mod.main_records(res)))
    lines = headline_mod.verdicts(h)
    assert len(lines) == len(h.columns) == len(SPLITS) * len(TASKS)
    width = build_mod.PageFlow("x").width
    size = build_mod.verdict_size(lines, width)
    if any(len(build_mod.wrap_text(ln, width, size)) > 1 for ln in lines):
        lines = headline_mod.verdicts(h, short=True)
    assert all(len(build_mod.wrap_text(ln, width, size)) == 1 for ln in lines)
    first = lines[0]
    agg = tables_mod.aggregate(build_mod.main_records(res))
    sel = agg[(agg["split"] == SPLITS[0]) & (agg["task"] == "forecast") & (agg["filter"] == "causal")]
    ok = sel[sel["status"] == "ok"].sort_values("sum_mae")
    win, lmi = ok.iloc[0], ok[ok["predictor"] == "rigid_body_lmi"].iloc[0]
    assert first.startswith(f"III: Low-speed, multi-load, forecast: {win['predictor']} {win['sum_mae']:.2f} ± ")
    assert f"vs rigid_body_lmi (best classical) {win['sum_mae'] - lmi['sum_mae']:+.2f}" in first
    assert "1 not converged" in first and "1 FAILED" in first  # mc_lstm (lowest error) and cnn_tcn
    page = " ".join(report["texts"]["benchmark.pdf"][1])
    assert sum(page.count(ln) for ln in lines) == len(lines)


def test_family_of_every_known_name():
    f = headline_mod.family_of
    assert f("persistence") == f("arx") == f("arx_inc") == f("persistence [zero-phase]") == headline_mod.BASELINES
    assert f("rigid_body_lmi") == f("cubic_friction") == f("classical_persistence") == headline_mod.CLASSICAL
    assert f("hybrid") == f("hybrid_inc") == f("gp_residual") == f("rff_residual") == f("gp") == headline_mod.SEMI
    assert f("cnn_tcn_opt") == f("mc_lstm") == f("tcn [zero-phase]") == f("cnn_tcn_inc") == headline_mod.NETWORKS
    assert f("something_new") == headline_mod.OTHER
    from learners.registry import REGISTRY

    assert all(f(name) != headline_mod.OTHER for name in REGISTRY)


def test_families_come_from_what_the_run_recorded_and_reports_import_no_learner():
    import re
    from pathlib import Path

    try:
        got = headline_mod.use_run_families({"records": [
            {"predictor": "mystery", "family": "structured_network"}, {"predictor": "arx", "family": "classical"}]})
        assert got == {"mystery": headline_mod.STRUCTURED, "arx": headline_mod.CLASSICAL}
        assert headline_mod.family_of("mystery") == headline_mod.STRUCTURED
        assert headline_mod.family_of("arx [zero-phase]") == headline_mod.CLASSICAL  # the record wins over the name
    finally:
        headline_mod.use_run_families({})
    assert headline_mod.family_of("mystery") == headline_mod.OTHER and headline_mod.family_of("delan") == \
        headline_mod.STRUCTURED
    src = Path(headline_mod.__file__).parent
    offenders = [p.name for p in src.glob("*.py") if re.search(r"^\s*(from|import) learners", p.read_text(), re.M)]
    assert not offenders, f"reports/ modules importing learners/: {offenders}"


def test_tables_three_to_five_as_the_paper_prints_them(report):
    main = report["texts"]["benchmark.pdf"]
    heads = [page[0] for page in main if page and page[0].startswith("Table ")]
    assert [h.split(":")[0] for h in heads] == ["Table III", "Table IV", "Table V"]
    res = report["res"]
    agg = tables_mod.aggregate(build_mod.main_records(res))
    table = paper_tables.paper_form(res, agg, SPLITS[0], "forecast")
    rows = {(r[0].text or prev, r[1].text): r for prev, r in _with_names(table.rows)}
    assert not any("REAL CURA6" in name for name, _ in rows)  # 7 joints here: the paper's 6-joint row is left out
    tcn = agg[(agg["split"] == SPLITS[0]) & (agg["task"] == "forecast") & (agg["predictor"] == "tcn")
              & (agg["filter"] == "causal")].iloc[0]
    mae = [float(c.text) for c in rows[("TCN", "MAE [Nm]")][2:2 + N_JOINTS]]
    assert np.allclose(mae, [tcn[f"mae{j}"] for j in range(1, N_JOINTS + 1)], atol=6e-3)
    pct = [float(c.text) for c in rows[("TCN", "Error [%]")][2:2 + N_JOINTS]]
    assert np.allclose(pct, [tcn[f"pct{j}"] for j in range(1, N_JOINTS + 1)], atol=0.06)
    labels = [name for name, _ in rows]
    assert labels.index("Mc-LSTM" + tables_mod.NOT_CONVERGED_MARK) < labels.index("TCN") < labels.index(
        "persistence")
    assert any(name.startswith("best classical: ") for name in labels)
    assert rows[("CNN-TCN", "MAE [Nm]")][-1].text == "FAILED"


def _with_names(rows):
    prev = ""
    for r in rows:
        prev = r[0].text or prev
        yield prev, r


def test_paper_rows_for_six_joints(tmp_path):
    """With six joints the paper's published row stands beside the results, labelled REAL CURA6."""
    res = {"run": {"simulated": True, "window": 16, "filters": FILTERS}, "records": [
        {"group": "main", "split": SPLITS[2], "task": "forecast", "predictor": p, "seed": s, "window": 16,
         "noise_scale": 1.0, "filter": "causal", "status": "ok",
         "metrics": metrics_mod.compute_all(*_six(np.random.default_rng(s), k), np.ones(300, bool))}
        for k, p in enumerate(("persistence", "arx", "cnn_tcn", "rigid_body_lmi", "hybrid")) for s in (0, 1)]}
    agg = tables_mod.aggregate(res["records"])
    table = paper_tables.paper_form(res, agg, SPLITS[2])
    names = [r[0].text for r in table.rows if r[0].text]
    paper = [r for r in table.rows if r[0].text.startswith("CNN-TCN, paper (REAL CURA6, other samples)")]
    assert paper and [c.text for c in paper[0][2:8]] == ["9.03", "5.38", "5.21", "0.702", "0.663", "0.63"]
    assert "ARX" in names and "best classical: rigid_body_lmi" in names and "best hybrid: hybrid" in names
    assert any("22.61" in n for n in table.notes)  # Table V's misprinted sum is explained on its page


def _six(rng, k):
    target = rng.normal(0.0, 20.0, size=(300, 6))
    return target + rng.normal(0.0, 0.5 + k, size=target.shape), target


def test_typeset_numbers_right_aligned_and_wide_tables_split():
    flow = build_mod.PageFlow("A wide typeset table", footer="SIMULATED data (CURA6 twin)")
    flow.new_page()
    header = [[("name", 1)] + [(f"metric {c} [Nm]", 1) for c in range(26)]]
    rows = [[typeset.Cell(f"row {r}", align="left")] + [typeset.Cell(f"{r * c:.3f} ± 0.001", bold=(r == c))
                                                         for c in range(26)] for r in range(40)]
    typeset.draw(flow, typeset.Table(header=header, rows=rows))
    texts = [t for f in flow.pages for t in f.findobj(Text) if t.get_visible() and t.get_text().strip()]
    assert len(flow.pages) > 1 and any(t.get_text().startswith("part 2 of") for t in texts)
    nums = [t for t in texts if t.get_text()[:1].isdigit()]
    assert nums and all(t.get_horizontalalignment() == "right" for t in nums)
    assert any(t.get_weight() == "bold" for t in nums)
    for f in flow.pages:
        assert not build_mod.text_overflow(f) and not _small_fonts(f)
        plt.close(f)


def test_failed_units_page_lists_the_reasons(report):
    pages = [p for p in report["texts"]["benchmark.pdf"] if any(t.startswith("Failed units (2)") for t in p)]
    assert pages, "no failed-units page"
    joined = " ".join(" ".join(p) for p in pages)
    assert "non-finite loss" in joined and "RuntimeError" in joined and "wrapping)" in joined


def test_learning_curve_page_per_split_and_task(report):
    res, texts = report["res"], report["texts"]["appendix.pdf"]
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


def test_pdfs_are_written_and_every_word_lies_inside_its_page(report):
    out = report["out"]
    for doc in build_mod.DOCUMENTS:
        pdf = out / doc
        assert pdf.exists() and pdf.stat().st_size > 10_000
    require(shutil.which("pdftotext"), "pdftotext (poppler-utils, which .ci/run installs) not installed: the word "
            "extents are not checked (the matplotlib extent check still covers the layout)")
    for doc in build_mod.DOCUMENTS:
        pages = _pdftotext_pages(out / doc)
        assert len(pages) == len(report["texts"][doc])
        bad = [f"{doc} page {k}: {w[4]!r} at x {w[0]:.0f}..{w[2]:.0f}, y {w[1]:.0f}..{w[3]:.0f}"
               for k, p in enumerate(pages, start=1) for w in p["words"]
               if w[0] < -0.5 or w[1] < -0.5 or w[2] > p["width"] + 0.5 or w[3] > p["height"] + 0.5]
        assert not bad, "\n".join(bad[:20])
    second = subprocess.run(["pdftotext", "-layout", "-f", "2", "-l", "2", str(out / "benchmark.pdf"), "-"],
                            check=True, capture_output=True, text=True).stdout
    assert "SIMULATED data (CURA6 twin)" in second and "Verdict" in second


def test_measured_data_is_labelled_measured(tmp_path):
    res = make_results(tmp_path, simulated=False)
    fig = next(build_mod.iter_pages(tmp_path, res))
    text = " ".join(_page_texts(fig))
    plt.close(fig)
    assert "MEASURED data (ur10e)" in text and "SIMULATED" not in text


def test_headline_command_writes_the_headline_pages(report, tmp_path):
    pdf = tmp_path / "headline.pdf"
    assert build_mod.main([str(report["out"]), "--headline", str(pdf)]) == 0
    assert pdf.read_bytes()[:5] == b"%PDF-"
    require(shutil.which("pdfinfo"), "pdfinfo (poppler-utils, which .ci/run installs) not installed: the page count "
            "is not checked")
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    assert re.search(r"^Pages:\s+2$", info, re.M), info  # the figure, the table and the verdict


def test_rebuild_command_needs_a_finished_run(tmp_path, capsys):
    assert build_mod.main([str(tmp_path)]) == 2
    assert "results.json not found" in capsys.readouterr().err


def test_long_text_continues_and_wide_tables_split():
    flow = build_mod.PageFlow("A page with too much text", footer="SIMULATED data (CURA6 twin)")
    flow.text("\n".join(f"line {k} " + "word " * 60 for k in range(60)), 9)
    header = [[(f"column {c} [unit]", 1) for c in range(40)]]
    rows = [[typeset.Cell(f"{r * c:.3f} ± 0.001") for c in range(40)] for r in range(12)]
    typeset.draw(flow, typeset.Table(header=header, rows=rows, repeat=1))
    assert len(flow.pages) > 4
    titles = [" ".join(_page_texts(f)) for f in flow.pages]
    assert all("(continued)" in t for t in titles[1:])
    assert any("part 2 of" in t for t in titles)
    for f in flow.pages:
        assert not build_mod.text_overflow(f) and not _small_fonts(f)
        plt.close(f)


def test_wrap_text_measures_proportional_text():
    width = 300.0
    for size in (7.0, 9.0, 12.0):
        lines = build_mod.wrap_text("WWWW MMMM 0000 " * 40 + LONG_WORD, width, size, "sans-serif", "bold")
        assert all(build_mod.figures.text_width(ln, size, "sans-serif", "bold") <= width for ln in lines)
        mono = build_mod.wrap_text("0123456789 " * 40, width, size, "monospace")
        assert all(len(ln) * build_mod.char_em() * size <= width for ln in mono)
