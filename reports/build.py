"""Build ``benchmark.pdf`` from a finished run's ``results.json`` (and the tables beside it).

``python -m reports.build [OUT_DIR]`` rebuilds the report without rerunning anything. The PDF is written with
matplotlib's PdfPages (no LaTeX needed): a title page from ``templates/title.txt`` with the automatically written
comparison, the tables, then the figures.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path
from string import Template

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from reports import figures  # noqa: E402

TEMPLATE = Path(__file__).resolve().parent / "templates" / "title.txt"
A4_LANDSCAPE = (11.69, 8.27)


def _text_page(pdf: PdfPages, text: str, title: str | None = None, size: float = 8.5) -> None:
    fig = plt.figure(figsize=A4_LANDSCAPE)
    y = 0.96
    if title:
        fig.text(0.04, y, title, fontsize=14, weight="bold", va="top")
        y -= 0.05
    fig.text(0.04, y, text, fontsize=size, va="top", family="monospace")
    pdf.savefig(fig)
    plt.close(fig)


def _table_page(pdf: PdfPages, df: pd.DataFrame, title: str, note: str = "") -> None:
    fig = plt.figure(figsize=A4_LANDSCAPE)
    fig.text(0.02, 0.97, title, fontsize=11, weight="bold", va="top")
    if note:
        fig.text(0.02, 0.935, note, fontsize=7, va="top", color="firebrick")
    ax = fig.add_axes([0.01, 0.02, 0.98, 0.88])
    ax.axis("off")
    if len(df):
        tab = ax.table(cellText=df.astype(str).values, colLabels=list(df.columns), loc="upper center",
                       cellLoc="center")
        tab.auto_set_font_size(False)
        tab.set_fontsize(5.2 if df.shape[1] > 12 else 7)
        tab.auto_set_column_width(list(range(df.shape[1])))
        tab.scale(1.0, 1.25)
    pdf.savefig(fig)
    plt.close(fig)


def build(out_dir: Path) -> Path:
    """Write ``out_dir/benchmark.pdf`` from ``out_dir/results.json``; return its path."""
    out_dir = Path(out_dir)
    res = json.loads((out_dir / "results.json").read_text())
    run = res["run"]
    simulated = bool(run["simulated"])
    banner = ("ALL NUMBERS BELOW COME FROM SIMULATED DATA (the CURA6 twin), not from a real robot."
              if simulated else f"Measured data: {run['dataset']}.")
    stage_times = "\n".join(f"  {k:<22} {v:8.1f} s" for k, v in run.get("stage_times", {}).items())
    if "units_compute_s" in run:
        stage_times += (f"\n  fit + predict time summed over all {run['units_total']} units (resumed ones included): "
                        f"{run['units_compute_s']:.0f} s")
    title = Template(TEMPLATE.read_text()).safe_substitute(
        data_banner=banner, profile=run["profile"], dataset=run["dataset"], config_hash=run["config_hash"],
        seeds=run["seeds"], window=run["window"], filters=run["filters"], started=run["started"],
        wall_time=f"{run['wall_s']:.0f} s ({run.get('units_cached', 0)} of {run.get('units_total', 0)} units "
                  "resumed from the cache of an earlier run, whose time is not included)"
        if run.get("units_cached") else f"{run['wall_s']:.0f} s", machine=run["machine"], versions=run["versions"],
        stage_times=stage_times or "  -")
    pdf_path = out_dir / "benchmark.pdf"
    tmp = out_dir / ".benchmark.pdf.tmp"
    with PdfPages(tmp) as pdf:
        _text_page(pdf, title, "torquebench report")
        summary = "\n".join(textwrap.fill(p, 140) for p in res.get("summary", []))
        _text_page(pdf, summary or "(no summary)", "Comparison (written automatically from the numbers)", 8)
        if "twin_summary" in res:
            _text_page(pdf, res["twin_summary"], "Data: the CURA6 twin (simulated)", 5.8)
        for tab in res.get("tables", []):
            df = pd.read_csv(out_dir / tab["csv"], dtype=str, keep_default_na=False)
            _table_page(pdf, df, tab["caption"], banner if simulated else "")
        if "identification" in res:
            ident = res["identification"]
            _text_page(pdf, ident.get("text", ""), ident.get("title", "Identification"), 7.5)
            if ident.get("validation"):
                fig = figures.identification_residuals(ident, simulated)
                pdf.savefig(fig)
                plt.close(fig)
        if res.get("excitation"):
            fig = figures.excitation(res["excitation"])
            pdf.savefig(fig)
            plt.close(fig)
        recs = res.get("records", [])
        for sw in res.get("sweeps", []):
            fn = figures.window_sweep if sw["kind"] == "window_sweep" else figures.noise_sweep
            fig = fn(recs, sw, simulated)
            pdf.savefig(fig)
            plt.close(fig)
        for cmp_ in res.get("comparisons", []):
            fig = figures.mae_comparison(res["aggregate"], cmp_["split"], cmp_["task"], cmp_["predictors"], simulated)
            pdf.savefig(fig)
            plt.close(fig)
        for tr in res.get("traces", []):
            fig = figures.traces(tr, tr["title"], simulated)
            pdf.savefig(fig)
            plt.close(fig)
    tmp.replace(pdf_path)
    return pdf_path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "out"
    print(build(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
