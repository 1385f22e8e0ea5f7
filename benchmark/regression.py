"""Metric regression references: the quick profile's results, stored in ``tests/reference/quick_metrics.json``.

``python -m benchmark bless`` reruns the quick profile and rewrites the references after an intended change;
``tests/test_metrics_regression.py`` reruns it and fails when a metric moves past its tolerance.

Tolerance of a (split, task, predictor, window, noise, filter) row's MAE sum over joints *and* of each joint's MAE,
justified by the seed spread:

* deterministic predictors (no seed dependence: persistence, ARX, classical models; seed std = 0) must reproduce
  their value to ``DET_RTOL`` (relative): only floating-point and solver round-off may move them;
* learned predictors: ``max(SEED_K * std_over_seeds, LEARNED_RTOL * mean, LEARNED_ATOL)`` — a move beyond three
  seed standard deviations (or 5 % where two seeds happen to agree closely) is a change, not noise.

A row whose status changed (a unit that failed, or stopped converging) is a failure of the comparison too.
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
from pathlib import Path

import numpy as np

from benchmark.paths import REPO_ROOT
from identification.files import atomic_write_json

logger = logging.getLogger(__name__)

REFERENCE = REPO_ROOT / "tests" / "reference" / "quick_metrics.json"
DET_RTOL = 2e-3
SEED_K = 3.0
LEARNED_RTOL = 0.05
LEARNED_ATOL = 0.02  # Nm


def row_key(r: dict) -> str:
    """A record's reference row (a size-sweep unit's training clips appended: ``|n4``)."""
    n = f"|n{r['train_clips']}" if r.get("train_clips") else ""
    return f"{r['split']}|{r['task']}|{r['predictor']}|w{r['window']}|x{r['noise_scale']:g}|{r.get('filter', '')}{n}"


def summarise(records: list[dict]) -> dict[str, dict]:
    """``row key -> {sum_mae, sum_mae_std, mae, mae_std, n_seeds, n_samples, status}`` (failed seeds count as
    ``status = "failed"`` and carry no numbers)."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(row_key(r), []).append(r)
    out = {}
    for key, rs in sorted(groups.items()):
        statuses = {r.get("status", "ok") for r in rs}
        status = "failed" if "failed" in statuses else ("not_converged" if "not_converged" in statuses else "ok")
        ms = [r["metrics"]["all"] for r in rs if r.get("metrics")]
        if status == "failed" or not ms:
            out[key] = {"status": "failed", "n_seeds": len(rs)}
            continue
        sums = np.array([m["sum_mae"] for m in ms])
        mae = np.array([m["mae"] for m in ms])
        out[key] = {"sum_mae": float(sums.mean()), "sum_mae_std": float(sums.std(ddof=1)) if sums.size > 1 else 0.0,
                    "mae": mae.mean(axis=0).tolist(),
                    "mae_std": (mae.std(axis=0, ddof=1) if sums.size > 1 else np.zeros(mae.shape[1])).tolist(),
                    "n_seeds": int(sums.size), "n_samples": int(ms[0]["n_samples"]), "status": status}
    return out


def tolerance(ref: dict, value: float | None = None, std: float | None = None) -> float:
    """Tolerance of the reference row's sum (or of one joint's ``value`` with its seed ``std``)."""
    v = ref["sum_mae"] if value is None else value
    sd = ref["sum_mae_std"] if std is None else std
    if ref["n_seeds"] > 1 and ref["sum_mae_std"] == 0.0:
        return DET_RTOL * abs(v) + 1e-9
    return max(SEED_K * sd, LEARNED_RTOL * abs(v), LEARNED_ATOL / (1 if value is None else len(ref["mae"])))


def compare(reference: dict[str, dict], current: dict[str, dict]) -> list[str]:
    """Human-readable failures (empty when every metric is within tolerance and no row is missing or new)."""
    failures = []
    for key in sorted(set(reference) | set(current)):
        if key not in current:
            failures.append(f"{key}: in the references but not produced by this run")
            continue
        if key not in reference:
            failures.append(f"{key}: produced by this run but has no reference (re-bless after an intended change)")
            continue
        ref, cur = reference[key], current[key]
        if cur.get("status", "ok") != ref.get("status", "ok"):
            failures.append(f"{key}: status {cur.get('status', 'ok')!r}, reference {ref.get('status', 'ok')!r}")
            continue
        if ref.get("status") == "failed":
            continue
        if cur["n_samples"] != ref["n_samples"]:
            failures.append(f"{key}: evaluated on {cur['n_samples']} samples, reference {ref['n_samples']}")
        tol = tolerance(ref)
        diff = cur["sum_mae"] - ref["sum_mae"]
        if abs(diff) > tol:
            failures.append(f"{key}: sum MAE {cur['sum_mae']:.4f} Nm vs reference {ref['sum_mae']:.4f} Nm "
                            f"(moved {diff:+.4f}, tolerance {tol:.4f})")
        for j, (c, r) in enumerate(zip(cur["mae"], ref["mae"])):
            tj = tolerance(ref, r, (ref.get("mae_std") or [0.0] * len(ref["mae"]))[j])
            if abs(c - r) > tj:
                failures.append(f"{key}: joint {j + 1} MAE {c:.4f} Nm vs reference {r:.4f} Nm "
                                f"(moved {c - r:+.4f}, tolerance {tj:.4f})")
    return failures


DET_LEARNED_FRAC = 0.10  # learned detectors: detected contacts may move by this fraction of the contacts (min 2)


def summarise_detection(records: list[dict]) -> dict[str, dict]:
    """``row key -> {detected, n, false_alarms}`` of the detection stage (main units, first seed)."""
    out = {}
    for r in records:
        d = r.get("detection")
        if d and d.get("status") == "ok":
            out[row_key(r)] = {"detected": int(d["all"]["detected"]), "n": int(d["all"]["n"]),
                               "false_alarms": int(d["false_alarms"])}
    return dict(sorted(out.items()))


def compare_detection(reference: dict[str, dict], current: dict[str, dict], deterministic: set[str]) -> list[str]:
    """Failures of the detection numbers: deterministic predictors exactly, learned ones within
    ``max(2, DET_LEARNED_FRAC n)`` detected contacts and false alarms."""
    failures = []
    for key in sorted(set(reference) | set(current)):
        if key not in current or key not in reference:
            failures.append(f"{key}: detection {'missing from this run' if key not in current else 'has no reference'}")
            continue
        ref, cur = reference[key], current[key]
        if cur["n"] != ref["n"]:
            failures.append(f"{key}: {cur['n']} injected contacts, reference {ref['n']}")
        tol = 0 if key in deterministic else max(2, int(DET_LEARNED_FRAC * ref["n"]))
        for f in ("detected", "false_alarms"):
            if abs(cur[f] - ref[f]) > tol:
                failures.append(f"{key}: {f} {cur[f]} vs reference {ref[f]} (tolerance {tol})")
    return failures


def deterministic_rows(metrics: dict[str, dict]) -> set[str]:
    """Rows whose seeds agree exactly (no seed dependence)."""
    return {k for k, v in metrics.items() if v.get("n_seeds", 0) > 1 and v.get("sum_mae_std") == 0.0}


def run_quick(out_dir: Path) -> list[dict]:
    """Run the quick profile into ``out_dir``; return its unit records."""
    from benchmark import config
    from benchmark.experiment import Runner

    Runner(config.load("quick"), out_dir, resume=False).run()
    return json.loads((out_dir / "results.json").read_text())["records"]


def cli_main(argv: list[str] | None = None) -> int:
    from benchmark.logs import configure_logging

    configure_logging()
    ap = argparse.ArgumentParser(prog="python -m benchmark bless", description="Rewrite the metric references "
                                 "from a fresh quick-profile run (after an intended change).")
    ap.add_argument("--out", default=None, help="run folder (default: a temporary folder)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        records = run_quick(out)
    summary, detection = summarise(records), summarise_detection(records)
    old = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else {}
    for line in compare(old.get("metrics", {}), summary) if old else []:
        print("changed:", line)
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(REFERENCE, {"profile": "quick", "note": __doc__.strip().splitlines()[0], "metrics": summary,
                                  "detection": detection})
    print(f"wrote {REFERENCE} ({len(summary)} metric rows)")
    return 0
