"""From how much data does learning win: the training-size sweep (config section ``size_sweep``).

Every listed predictor is trained on nested subsets of a split's training clips (whole clips or runs) and scored on
the split's test samples, which are the same at every size; the validation clips (``split_options.val_by``) are the
split's own at every size too, so only the amount of training data changes along a curve.

* **Nested subsets** (:func:`training_clips`): the split's training clips are ranked by :func:`spread_order` over
  their own order (the twin sorts a set's clips by the quantity the set varies: payload or speed), so the first
  clip is the middle one and every prefix spans the range evenly; clips a dataset adds beyond the split's own
  (:attr:`benchmark.data.splits.Split.extra_train`, e.g. the twin's newly generated clips of the same set) rank
  after them, in the dataset's order. Size ``n`` trains on the first ``n`` ranked clips, concatenated in pool order,
  so each size holds every smaller one and the size equal to the split's own count is the main tables' unit itself.
* **Sizes** (:func:`resolve_sizes`): counts of clips, or fractions (< 1) of the split's own training clips; refused
  up front (exit 2, naming the key) when not increasing, below one clip, or beyond what the dataset can give.
* **Crossover** (:func:`crossovers`): per learned predictor, the smallest size at which it beats the best classical
  model *beyond the spread*: its mean plus its spread lies below the best classical mean minus that one's spread
  and at least :data:`MIN_REL_MARGIN` below it, both converged, both with at least :data:`MIN_SEEDS` seeds; else
  "not up to N samples". Only predictors scored on
  the same samples with the same information (one split, one task) are compared.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from benchmark.errors import ConfigError

logger = logging.getLogger(__name__)

#: the unit group of the sweep
GROUP = "size_sweep"
#: seeds a crossover claim needs (a spread over seeds)
MIN_SEEDS = 2
#: the least relative margin of a crossover, as of a win in :mod:`benchmark.compare` (deterministic classical
#: models have no spread over seeds: beyond their spread alone a 0.1 % lead would count)
MIN_REL_MARGIN = 0.01
#: families whose crossover is reported (the learned ones) and the one they are measured against
LEARNED = ("semi_parametric", "network", "structured_network")
REFERENCE = "classical"


def spread_order(n: int) -> list[int]:
    """Indices ``0..n-1`` so that every prefix spreads evenly over the list: the middle one first, then always the
    index farthest from those taken (ties to the lower index)."""
    if n <= 0:
        return []
    order = [(n - 1) // 2]
    dist = np.abs(np.arange(n) - order[0]).astype(float)
    dist[order[0]] = -1.0
    while len(order) < n:
        i = int(np.argmax(dist))
        order.append(i)
        dist = np.minimum(dist, np.abs(np.arange(n) - i))
        dist[order] = -1.0
    return order


def resolve_sizes(sizes: Sequence[float], n_own: int, available: int | None = None, where: str = "") -> list[int]:
    """Clip counts of ``sizes`` (counts, or fractions < 1 of the ``n_own`` training clips of the split), checked:
    at least one clip each, strictly increasing after rounding, at most ``available`` (None: unbounded)."""
    counts = []
    for s in sizes:
        n = int(round(s * n_own)) if s < 1 else int(s)
        if n < 1:
            raise ConfigError(f"config key 'size_sweep.sizes': {s:g} of the {n_own} training clips of {where} is "
                              f"{s * n_own:.2f} clips, below the smallest trainable size (one whole clip)")
        counts.append(n)
    if any(b <= a for a, b in zip(counts, counts[1:])):
        raise ConfigError(f"config key 'size_sweep.sizes' = {list(sizes)}: {counts} clips of {where} after "
                          "rounding; expected strictly increasing sizes")
    if available is not None and counts and counts[-1] > available:
        raise ConfigError(f"config key 'size_sweep.sizes' = {list(sizes)}: {where} has {available} training clips "
                          f"(its own {n_own} and what the dataset adds), {counts[-1]} asked for")
    return counts


def training_clips(split, n: int) -> list:
    """The first ``n`` training clips of ``split`` in the sweep's nested order (module docstring), in pool order."""
    pool = list(split.train) + list(split.extra_train)
    if not 1 <= n <= len(pool):
        raise ValueError(f"split {split.name}: {n} training clips asked for, it has {len(pool)} (with the sweep's)")
    rank = spread_order(len(split.train)) + list(range(len(split.train), len(pool)))
    return [pool[i] for i in sorted(rank[:n])]


def sweep_splits(cfg: dict, split_names: Iterable[str], default: str) -> list[str]:
    """The unit splits of the sweep: those ``size_sweep.split`` names (one name or a list), or every fold of a
    rotation of that base name; the dataset's default split when it has none of them (as the window sweep does)."""
    from benchmark.data.splits import parse_fold

    names = list(split_names)
    want = cfg["size_sweep"]["split"]
    wants = [want] if isinstance(want, str) else list(want)
    hit = [s for s in names if s in wants or parse_fold(s)[0] in wants]
    return hit or [default]


def attach_pools(dataset, cfg: dict, splits: dict) -> None:
    """Give each sweep split the extra training clips its largest size needs (``Split.extra_train``, from
    ``dataset.extra_training_clips``); :class:`ConfigError` when the sizes ask for more than the data hold."""
    sw = cfg["size_sweep"]
    if not sw["enabled"] or not sweep_tasks(cfg):
        return
    from benchmark.data.splits import train_validation

    for name in sweep_splits(cfg, splits, dataset.default_split(cfg)):
        sp = splits[name]
        counts = resolve_sizes(sw["sizes"], len(sp.train), where=f"split {name}")
        need = counts[-1] - len(sp.train)
        if need <= 0:
            continue
        extra = list(dataset.extra_training_clips(cfg, sp, need))
        if sp.val_mode == "block":  # the same protocol: the tail of a clip never trains
            extra = train_validation(extra, "block")[0]
        resolve_sizes(sw["sizes"], len(sp.train), available=len(sp.train) + len(extra),
                      where=f"split {name} of dataset {cfg['dataset']!r}")
        sp.extra_train = extra[:need]
        logger.info(f"size sweep: split {name} gets {need} training clips beyond its own {len(sp.train)} "
                    f"({', '.join(c.meta.name for c in sp.extra_train[:4])}{' ...' if need > 4 else ''})")


def sweep_tasks(cfg: dict) -> list[str]:
    """The tasks the sweep runs: those of ``size_sweep.predictors`` that are tasks of the run."""
    return [t for t, names in cfg["size_sweep"]["predictors"].items() if names and t in cfg["tasks"]]


def sweep_plan(cfg: dict, splits: dict, default: str) -> list[tuple[str, str, str, int, int]]:
    """The sweep's units as ``(split, task, predictor, seed, train_clips)``; the size equal to the split's own
    training clips is the main tables' unit (``train_clips = 0``)."""
    sw = cfg["size_sweep"]
    if not sw["enabled"] or not sweep_tasks(cfg):
        return []
    plan = []
    for split in sweep_splits(cfg, splits, default):
        n_own = len(splits[split].train)
        for n in resolve_sizes(sw["sizes"], n_own, where=f"split {split}"):
            for task in sweep_tasks(cfg):
                for name in sw["predictors"][task]:
                    for seed in sw["seeds"]:
                        plan.append((split, task, name, seed, 0 if n == n_own else n))
    return plan


# --- the curves ---------------------------------------------------------------------------------------------------
def _sum_mae(rec: dict) -> float | None:
    m = (rec.get("metrics") or {}).get("all")
    return float(np.sum(m["mae"])) if m else None


def curve_table(records: Iterable[dict], cfg: dict, splits: dict, families: dict[str, str],
                default: str = "") -> pd.DataFrame:
    """One row per (split, task, predictor, size): ``train_clips``, ``train_samples`` (training windows, mean over
    folds), ``sum_mae`` (mean over folds and seeds) [Nm], ``seed_std`` (mean over folds of the spread over seeds),
    ``fold_std`` (spread of the fold means; 0 without folds), ``spread`` (their sum: the spread a claim must
    clear), ``n_seeds``, ``n_folds``, ``status`` (ok, not_converged, failed) and ``family``; ``default``: the
    dataset's default split (the sweep's when its own split is not the dataset's)."""
    from benchmark.data.splits import parse_fold
    from benchmark.tables import record_status

    sw = cfg["size_sweep"]
    if not sw["enabled"]:
        return pd.DataFrame()
    unit_splits = sweep_splits(cfg, splits, default)
    own = {s: len(splits[s].train) for s in unit_splits if s in splits}
    sizes = {s: set(resolve_sizes(sw["sizes"], n, where=f"split {s}")) for s, n in own.items()}
    groups: dict[tuple, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if r.get("split") not in own or r.get("window") != cfg["window"] or r.get("task") not in sw["predictors"] \
                or r.get("predictor") not in sw["predictors"][r["task"]] or r.get("seed") not in sw["seeds"]:
            continue
        if r.get("group") not in (GROUP, "main") or r.get("filter") != cfg["accel_filter"][r["task"]]:
            continue
        n = int(r.get("train_clips") or own[r["split"]])
        if n not in sizes[r["split"]]:  # a main unit at a size the sweep does not ask for
            continue
        base = parse_fold(r["split"])[0]
        groups[(base, r["task"], r["predictor"], n)][r["split"]].append(r)
    rows = []
    for (base, task, name, n), by_split in groups.items():
        statuses = [record_status(r) for rs in by_split.values() for r in rs]
        status = "failed" if "failed" in statuses else "not_converged" if "not_converged" in statuses else "ok"
        means, stds, samples, seeds = [], [], [], set()
        for rs in by_split.values():
            vals = [v for v in (_sum_mae(r) for r in rs) if v is not None]
            if vals:
                means.append(float(np.mean(vals)))
                stds.append(float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0)
            samples.append(float(np.mean([r.get("n_train", 0) for r in rs])))
            seeds |= {r.get("seed") for r in rs}
        ok = status != "failed" and len(means) == len(by_split)
        fold_std = float(np.std(means, ddof=1)) if ok and len(means) > 1 else 0.0
        seed_std = float(np.mean(stds)) if ok else math.nan
        rows.append({"split": base, "task": task, "predictor": name, "family": families.get(name, "other"),
                     "train_clips": n, "train_samples": float(np.mean(samples)),
                     "sum_mae": float(np.mean(means)) if ok else math.nan, "seed_std": seed_std,
                     "fold_std": fold_std, "spread": seed_std + fold_std if ok else math.nan,
                     "n_seeds": len(seeds), "n_folds": len(by_split), "status": status})
    if not rows:
        return pd.DataFrame()
    return pd.DataFrame(rows).sort_values(["split", "task", "predictor", "train_clips"]).reset_index(drop=True)


def best_classical(curve: pd.DataFrame) -> pd.DataFrame:
    """Per (split, task, size), the converged classical row of least mean sum MAE."""
    ok = curve[(curve["family"] == REFERENCE) & (curve["status"] == "ok") & curve["sum_mae"].notna()]
    if ok.empty:
        return ok
    return ok.loc[ok.groupby(["split", "task", "train_clips"])["sum_mae"].idxmin()].reset_index(drop=True)


def crossovers(curve: pd.DataFrame) -> list[dict]:
    """Per (split, task) and learned predictor: the smallest size at which it beats the best classical model beyond
    the spread (module docstring), with a one-line ``text``."""
    if curve.empty:
        return []
    ref = best_classical(curve)
    out = []
    for (split, task, name), rows in curve.groupby(["split", "task", "predictor"], sort=True):
        fam = rows["family"].iloc[0]
        if fam not in LEARNED:
            continue
        hit, largest, few_seeds = None, rows["train_samples"].max(), None
        for _, r in rows.sort_values("train_clips").iterrows():
            c = ref[(ref["split"] == split) & (ref["task"] == task) & (ref["train_clips"] == r["train_clips"])]
            if c.empty or r["status"] != "ok" or not math.isfinite(r["sum_mae"]):
                continue
            c = c.iloc[0]
            beats = r["sum_mae"] + r["spread"] < c["sum_mae"] - c["spread"] and \
                r["sum_mae"] < (1.0 - MIN_REL_MARGIN) * c["sum_mae"]
            if min(r["n_seeds"], c["n_seeds"]) < MIN_SEEDS:
                if beats and few_seeds is None:  # the rule holds on this spread, but it is not a claim
                    few_seeds = (r, c)
                continue
            if beats:
                hit = (r, c)
                break
        if hit is None:
            text = (f"{name}: does not beat the best classical model beyond the spread up to "
                    f"{largest:,.0f} training samples")
            if few_seeds is not None:
                r, c = few_seeds
                n, k = int(r["train_clips"]), int(min(r["n_seeds"], c["n_seeds"]))
                text = (f"{name}: no crossover claimed up to {largest:,.0f} training samples: {k} seed per size, "
                        f"a claim needs {MIN_SEEDS}; on that seed's spread it beats {c['predictor']} from {n} "
                        f"training clip{'s' if n != 1 else ''} ({r['sum_mae']:.2f} ± {r['spread']:.2f} against "
                        f"{c['sum_mae']:.2f} ± {c['spread']:.2f} Nm)")
            out.append({"split": split, "task": task, "predictor": name, "family": fam, "train_clips": None,
                        "train_samples": None, "up_to_samples": float(largest), "text": text})
            continue
        r, c = hit
        n = int(r["train_clips"])
        text = (f"{name}: beats {c['predictor']} beyond the spread from {n} training clip{'s' if n != 1 else ''} "
                f"({r['train_samples']:,.0f} samples): {r['sum_mae']:.2f} ± {r['spread']:.2f} against "
                f"{c['sum_mae']:.2f} ± {c['spread']:.2f} Nm")
        out.append({"split": split, "task": task, "predictor": name, "family": fam,
                    "train_clips": int(r["train_clips"]), "train_samples": float(r["train_samples"]),
                    "up_to_samples": float(largest), "text": text})
    return out


def to_markdown(curve: pd.DataFrame, label: str) -> str:
    """The curve as one Markdown table per (split, task): a row per predictor, a column per size."""
    lines = [f"# Training-size sweep — {label}", "",
             "Sum of MAE over joints [Nm], mean ± spread (seeds, plus folds where the split has them), on the same "
             "test samples at every size; † not converged, ✗ failed.", ""]
    for (split, task), sel in curve.groupby(["split", "task"], sort=False):
        sizes = sorted(sel["train_clips"].unique())
        samples = {n: sel[sel["train_clips"] == n]["train_samples"].mean() for n in sizes}
        lines += [f"## {split}, {task.replace('_', ' ')}", "",
                  "| predictor | family | " + " | ".join(f"{n} clip{'s' if n != 1 else ''} ({samples[n]:,.0f})"
                                                          for n in sizes) + " |",
                  "|---|---|" + "---|" * len(sizes)]
        for name, rows in sel.groupby("predictor", sort=True):
            cells = []
            for n in sizes:
                r = rows[rows["train_clips"] == n]
                if r.empty:
                    cells.append("")
                    continue
                r = r.iloc[0]
                if r["status"] == "failed":
                    cells.append("✗")
                    continue
                mark = "†" if r["status"] == "not_converged" else ""
                cells.append(f"{r['sum_mae']:.2f} ± {r['spread']:.2f}{mark}")
            lines.append(f"| {name} | {rows['family'].iloc[0]} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
