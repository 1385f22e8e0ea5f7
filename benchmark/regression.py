"""Metric regression references: the quick profile's results, stored in ``tests/reference/quick_metrics.json``.

``python -m benchmark bless`` reruns the quick profile and rewrites the references after an intended change;
``tests/test_metrics_regression.py`` reruns it and fails when a metric moves past its tolerance.

Tolerance of a (split, task, predictor) six-joint MAE sum, justified by the seed spread:

* deterministic predictors (no seed dependence: persistence, classical models; seed std = 0) must reproduce
  their value to ``DET_RTOL`` (relative): only floating-point and solver round-off may move them;
* learned predictors: ``max(SEED_K * std_over_seeds, LEARNED_RTOL * mean, LEARNED_ATOL)`` — a move beyond three
  seed standard deviations (or 10 % where two seeds happen to agree closely) is a change, not noise.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from benchmark.store import REPO_ROOT, atomic_write_json

REFERENCE = REPO_ROOT / "tests" / "reference" / "quick_metrics.json"
DET_RTOL = 2e-3
SEED_K = 3.0
LEARNED_RTOL = 0.10
LEARNED_ATOL = 0.05  # Nm


def summarise(records: list[dict]) -> dict[str, dict]:
    """``"split|task|predictor|window|noise" -> {sum_mae, sum_mae_std, mae, n_seeds, n_samples}``."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        key = f"{r['split']}|{r['task']}|{r['predictor']}|w{r['window']}|x{r['noise_scale']:g}"
        groups.setdefault(key, []).append(r["metrics"]["all"])
    out = {}
    for key, ms in sorted(groups.items()):
        sums = np.array([m["sum_mae"] for m in ms])
        out[key] = {"sum_mae": float(sums.mean()), "sum_mae_std": float(sums.std(ddof=1)) if sums.size > 1 else 0.0,
                    "mae": np.mean([m["mae"] for m in ms], axis=0).tolist(), "n_seeds": int(sums.size),
                    "n_samples": int(ms[0]["n_samples"])}
    return out


def tolerance(ref: dict) -> float:
    if ref["n_seeds"] > 1 and ref["sum_mae_std"] == 0.0:
        return DET_RTOL * abs(ref["sum_mae"])
    return max(SEED_K * ref["sum_mae_std"], LEARNED_RTOL * abs(ref["sum_mae"]), LEARNED_ATOL)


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
        if cur["n_samples"] != ref["n_samples"]:
            failures.append(f"{key}: evaluated on {cur['n_samples']} samples, reference {ref['n_samples']}")
        tol = tolerance(ref)
        diff = cur["sum_mae"] - ref["sum_mae"]
        if abs(diff) > tol:
            failures.append(f"{key}: sum MAE {cur['sum_mae']:.4f} Nm vs reference {ref['sum_mae']:.4f} Nm "
                            f"(moved {diff:+.4f}, tolerance {tol:.4f})")
    return failures


def run_quick(out_dir: Path, log=print) -> list[dict]:
    """Run the quick profile into ``out_dir``; return its unit records."""
    from benchmark import config
    from benchmark.experiment import Runner

    Runner(config.load("quick"), out_dir, resume=False, log=log).run()
    return json.loads((out_dir / "results.json").read_text())["records"]


def cli_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmark bless", description="Rewrite the metric references "
                                 "from a fresh quick-profile run (after an intended change).")
    ap.add_argument("--out", default=None, help="run folder (default: a temporary folder)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        summary = summarise(run_quick(out))
    old = json.loads(REFERENCE.read_text())["metrics"] if REFERENCE.exists() else {}
    for line in compare(old, summary) if old else []:
        print("changed:", line)
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(REFERENCE, {"profile": "quick", "note": __doc__.strip().splitlines()[0], "metrics": summary})
    print(f"wrote {REFERENCE} ({len(summary)} metric rows)")
    return 0
