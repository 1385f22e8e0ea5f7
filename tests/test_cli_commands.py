"""Commands and run paths each driven once: a run with a failed unit (exit 1, every table and report written),
``run --no-resume``, ``model``, ``bless`` and a full ``python -m reports.build OUT``.

The runs start from the session's finished tiny run (``tiny_run`` in tests/conftest.py), copied: only the units a
test is about are computed."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmark import cli, regression
from benchmark.experiment import cli_main
from tests.conftest import copy_run
from tests.test_run_integrity import TINY

REPO = Path(__file__).resolve().parents[1]
SETS = sum((["--set", s] for s in TINY), [])
DOCUMENTS = ("benchmark.pdf", "appendix.pdf", "report.html")


def _run_args(out: Path, *extra: str) -> list[str]:
    return ["--profile", "quick", "--out", str(out), *extra, *SETS]


def _written(out: Path) -> set[str]:
    """What a run wrote besides its unit records and caches: tables, aggregates, results, report."""
    return {str(p.relative_to(out)) for p in out.rglob("*")
            if p.is_file() and p.parts[len(out.parts)] not in ("units", ".figure_cache") and not p.name.startswith(".")}


def _unit_files(out: Path) -> dict[str, Path]:
    """predictor -> its unit record (the tiny run has one unit per predictor)."""
    return {json.loads(f.read_text())["record"]["predictor"]: f for f in (out / "units").glob("*.json")}


def test_a_failed_unit_exits_1_and_every_table_is_still_written(tiny_run, tmp_path, monkeypatch, capsys, logs):
    from learners.arx import ARXPredictor

    out = copy_run(tiny_run, tmp_path / "o", only=("units", ".figure_cache"))  # no table, result nor report
    _unit_files(out)["arx_inc"].unlink()  # ARX is computed again, and fails

    def broken(self, *a, **kw):
        raise RuntimeError("injected failure")

    monkeypatch.setattr(ARXPredictor, "fit", broken)
    assert cli_main(_run_args(out)) == 1
    assert any("3 units: 2 from the cache, 1 to compute" in m for m in logs)
    assert any("1 unit(s) FAILED" in m and "exit status 1" in m for m in logs)
    assert _written(out) == _written(tiny_run)  # every table, aggregate and document of the run that did not fail
    res = json.loads((out / "results.json").read_text())
    assert res["run"]["units_failed"] == 1
    (failed,) = [r for r in res["records"] if r["status"] == "failed"]
    assert failed["predictor"] == "arx_inc" and "RuntimeError: injected failure" in failed["failure"]
    assert "arx_inc" not in _unit_files(out)  # a failed unit is never cached
    for tab in res["tables"]:
        rows = {line.split(",")[0]: line for line in (out / tab["csv"]).read_text().splitlines()[1:]}
        assert "failed" in rows["arx_inc"].lower() and "persistence" in rows, tab["csv"]
    for doc in DOCUMENTS:
        assert (out / doc).stat().st_size > 1000, doc


def test_no_resume_recomputes_every_cached_unit(tiny_run, tmp_path, logs):
    out = copy_run(tiny_run, tmp_path / "o")  # a finished run, rerun in place
    before = {name: f.stat().st_mtime_ns for name, f in _unit_files(out).items()}
    assert len(before) == 3
    assert cli_main(_run_args(out, "--no-resume")) == 0
    assert any("3 units: 0 from the cache, 3 to compute" in m for m in logs)
    assert json.loads((out / "results.json").read_text())["run"]["units_cached"] == 0
    after = {name: f.stat().st_mtime_ns for name, f in _unit_files(out).items()}
    assert after.keys() == before.keys() and all(after[k] > before[k] for k in before)  # every record rewritten
    for csv in (tiny_run / "tables").glob("*.csv"):  # computed again, to the same numbers
        assert (out / "tables" / csv.name).read_text() == csv.read_text(), csv.name


def test_model_command_prints_the_cura6_model(capsys):
    assert cli.main(["model"]) == 0
    bare = capsys.readouterr().out
    assert cli.main(["model", "--payload", "2"]) == 0
    loaded = capsys.readouterr().out
    assert bare.startswith("CURA6") and "36 of 60" in bare  # a 6R arm, joint 1 vertical: 36 base inertial parameters
    assert "b36 =" in bare and "b37 =" not in bare

    def link_masses(text: str) -> list[float]:
        rows = [ln for ln in text.splitlines() if "|" in ln and ln.split()[0].isdigit()]
        return [float(ln.split("|")[1].split()[0]) for ln in rows]

    m0, m2 = link_masses(bare), link_masses(loaded)
    assert len(m0) == 6 and m2[:5] == m0[:5] and m2[5] == pytest.approx(m0[5] + 2.0)  # the payload on the flange
    err = float(bare.split("max |Y theta - rnea| = ")[1].split()[0])
    assert err < 1e-9  # the regressor reproduces the inverse dynamics
    with pytest.raises(SystemExit) as exc:  # argparse's refusal of a bad option
        cli.main(["model", "--payload", "heavy"])
    assert exc.value.code == 2


def test_bless_rewrites_the_references_and_names_what_changed(tiny_run, tmp_path, monkeypatch, capsys):
    """``bless`` with the quick-profile run replaced by the tiny run's records (the run itself is what
    tests/test_metrics_regression.py drives): the references written, read back equal, a moved row named."""
    records = json.loads((tiny_run / "results.json").read_text())["records"]
    ref = tmp_path / "reference" / "quick_metrics.json"
    runs: list[Path] = []

    def run_quick(out_dir: Path) -> list[dict]:
        runs.append(Path(out_dir))
        return json.loads(json.dumps(records))

    monkeypatch.setattr(regression, "REFERENCE", ref)
    monkeypatch.setattr(regression, "run_quick", run_quick)
    assert cli.main(["bless"]) == 0
    text = capsys.readouterr().out
    written = json.loads(ref.read_text())
    assert written["profile"] == "quick" and written["metrics"] == regression.summarise(records)
    assert written["detection"] == regression.summarise_detection(records)
    assert f"wrote {ref} ({len(written['metrics'])} metric rows)" in text and "changed:" not in text
    assert not runs[0].exists()  # without --out: a temporary folder, gone afterwards
    assert regression.compare(written["metrics"], regression.summarise(records)) == []

    moved = [r for r in records if r["predictor"] == "persistence"][0]
    moved["metrics"]["all"]["sum_mae"] *= 1.5  # what the next quick run returns
    keep = tmp_path / "bless_out"
    assert cli.main(["bless", "--out", str(keep)]) == 0
    text = capsys.readouterr().out
    changed = [ln for ln in text.splitlines() if ln.startswith("changed:")]
    assert changed and all(regression.row_key(moved) in ln for ln in changed), text
    assert runs[1] == keep
    rewritten = json.loads(ref.read_text())["metrics"][regression.row_key(moved)]
    assert rewritten["sum_mae"] == pytest.approx(moved["metrics"]["all"]["sum_mae"])


def test_reports_build_rebuilds_every_document_of_a_finished_run(tiny_run, tmp_path):
    from pypdf import PdfReader

    out = copy_run(tiny_run, tmp_path / "o")
    shutil.rmtree(out / ".figure_cache")  # every figure drawn anew
    for p in [*out.glob("*.pdf"), *out.glob("*.inputs"), out / "report.html"]:
        p.unlink()
    proc = subprocess.run([sys.executable, "-m", "reports.build", str(out)], cwd=REPO, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "(unchanged" not in proc.stdout, proc.stdout
    assert "0 from the cache" in proc.stdout and " figures drawn" in proc.stdout
    for doc in DOCUMENTS:
        assert str(out / doc) in proc.stdout and (out / doc).stat().st_size > 1000, doc
    for doc in ("benchmark.pdf", "appendix.pdf"):  # the same pages as the run's own report
        assert len(PdfReader(out / doc).pages) == len(PdfReader(tiny_run / doc).pages) > 0, doc
    assert "SIMULATED" in (out / "report.html").read_text()
