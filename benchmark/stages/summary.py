"""The automatically written comparison: plain statements read off the aggregate table, nothing the numbers do not
show. A ranking is only stated between converged models (``status == "ok"``), scored on the same samples with the
same information (one split and task); every paragraph that ranks says so."""

from __future__ import annotations

import numpy as np

ORDER = ["cnn_tcn_opt", "cnn_tcn", "tcn", "mc_lstm"]  # the paper's claimed ordering (best first)


def is_network(row_name: str) -> bool:
    """Is a table row (a registry name, possibly followed by a note such as a filter) a network? The class tag
    ``is_network`` of :mod:`learners.base` decides, not a list of names."""
    from learners.registry import REGISTRY

    entry = REGISTRY.get(row_name.split(" ")[0])
    return entry is not None and entry[0].is_network


def _fmt_row(r) -> str:
    return f"{r['predictor']} ({r['sum_mae']:.2f} ± {r['sum_mae_std']:.2f} Nm)"


def _beats(a, b) -> bool:
    """``a`` below ``b`` beyond the seed spread."""
    return a.sum_mae + max(a.sum_mae_std, 0.0) < b.sum_mae - max(b.sum_mae_std, 0.0)


def write_summary(ctx, aggregate: list[dict], records: list[dict], noise_floor: dict) -> list[str]:
    """The report's written comparison (paragraphs) from the tables stage's ``aggregate``, the unit ``records``
    (failures, convergence) and the ``noise_floor``."""
    import pandas as pd

    cfg = ctx.cfg
    agg = pd.DataFrame(aggregate)
    ref = ("; rows marked REAL CURA6 in the tables are the paper's published values on other data and are not "
           "compared on equal samples" if ctx.dataset.paper_reference else "")
    paras = [f"All figures are from {ctx.dataset.label}{ref}. Rankings below are stated only "
             "between converged models scored on the same samples with the same information (one split and task); "
             "differences smaller than the spread over seeds are ties. Errors are sums over joints."]
    if agg.empty:
        return paras
    if "status" not in agg:
        agg["status"] = "ok"
    failed = [r for r in records if r.get("status") == "failed"]
    if failed:
        paras.append(f"{len(failed)} unit(s) FAILED and are not results: "
                     + "; ".join(f"{r['predictor']} ({r['split']}, {r['task']}, seed {r['seed']}): {r.get('failure')}"
                                 for r in failed[:8]) + (" ..." if len(failed) > 8 else "."))
    main = agg[(agg.window == cfg["window"]) & (agg.noise_scale == ctx.base_variant)]
    for split in main.split.unique():
        for task in cfg["tasks"]:
            text = _split_paragraph(main, split, task, cfg["accel_filter"])
            if text is not None:
                paras.append(text)
    sweep = _noise_sweep_paragraph(ctx, records)
    if sweep is not None:
        paras.append(sweep)
    for key, nf in noise_floor.items():
        if key.endswith(f"@{float(cfg['twin']['noise_scale']):g}"):
            paras.append(f"Noise floor {key.split('@')[0]}: MAE of measured vs noise-free torque "
                         f"{nf['sum_mae']:.2f} Nm (sum over joints); no predictor of the measured torque can be "
                         "expected far below it.")
    return paras


def _split_paragraph(main, split: str, task: str, accel_filter: dict) -> str | None:
    """The paragraph of one split and task (rows with the task's default filter of ``accel_filter`` ranked; None
    without rows): the best
    converged rows and the references, the networks against ARX, persistence and the paper's ordering for the
    forecast task, the look-ahead rows apart."""
    both = main[(main.split == split) & (main.task == task)].sort_values("sum_mae")
    if both.empty:
        return None
    default = accel_filter[task]
    sel = both[both["filter"] == default] if "filter" in both else both
    look_ahead = both[both["filter"] != default] if "filter" in both else both.iloc[:0]
    ok = sel[sel.status == "ok"]
    nc = sel[sel.status == "not_converged"]
    text = f"{split}, {task} ({default} filter)"
    if len(ok):
        best = ok.iloc[0]
        text += f": best converged {_fmt_row(best)}"
        if len(ok) > 1:
            second = ok.iloc[1]
            text += f"; next {_fmt_row(second)}" + ("" if _beats(best, second) else
                                                    " — within the seed spread, a tie")
        for ref in ("persistence", "arx_inc", "arx", "rigid_body_lmi"):
            r = ok[ok.predictor == ref]
            if len(r) and ref != best.predictor:
                text += f"; {ref} {r.iloc[0].sum_mae:.2f} Nm ({r.iloc[0].sum_mae / best.sum_mae:.2f}x)"
    if len(nc):
        text += (f". NOT CONVERGED (no ranking claimed): {', '.join(nc.predictor)}")
    arx_name = "arx_inc" if (ok.predictor == "arx_inc").any() else "arx"
    arx = ok[ok.predictor == arx_name]
    nets = ok[ok.predictor.map(is_network)]
    if len(arx) and len(nets):
        a = arx.iloc[0]
        beat = [p for p, (_, r) in zip(nets.predictor, nets.iterrows()) if _beats(r, a)]
        worse = [p for p, (_, r) in zip(nets.predictor, nets.iterrows()) if _beats(a, r)]
        text += (f". Against {arx_name} ({a.sum_mae:.2f} Nm): beyond the seed spread better "
                 + (", ".join(beat) if beat else "none") + "; worse " + (", ".join(worse) if worse else "none"))
    if task.startswith("forecast"):
        per = ok[ok.predictor == "persistence"]
        if len(per):
            names = [p for p, (_, r) in zip(ok.predictor, ok.iterrows())
                     if p != "persistence" and _beats(r, per.iloc[0])]
            text += (f". Beat persistence beyond the seed spread: {', '.join(names)}" if names
                     else ". No converged predictor beat persistence beyond the seed spread")
        vals = {p: ok[ok.predictor == p].sum_mae.iloc[0] for p in ORDER if (ok.predictor == p).any()}
        if len(vals) == len(ORDER):
            holds = all(vals[a] <= vals[b] for a, b in zip(ORDER, ORDER[1:]))
            text += (". Among converged models the paper's ordering CNN-TCN optimised < CNN-TCN < TCN < "
                     "Mc-LSTM " + ("holds here" if holds else "does not hold here: "
                                   + " < ".join(sorted(vals, key=vals.get))))
        elif any((sel.predictor == p).any() for p in ORDER):
            text += ". The paper's ordering is not assessed: not all four of its models converged"
    if len(look_ahead):
        text += (". With the paper's look-ahead (zero-phase) preprocessing, not ranked with the causal rows: "
                 + ", ".join(f"{r.predictor} {r.sum_mae:.2f} Nm" for _, r in look_ahead.iterrows()))
    return text + "."


def _noise_sweep_paragraph(ctx, records: list[dict]) -> str | None:
    """The noise sweep's paragraph: which converged predictor is below persistence at which noise scale (None
    without a sweep)."""
    cfg = ctx.cfg
    ns = cfg["noise_sweep"]
    if not (ns["enabled"] and len(ctx.dataset.variants(cfg)) > 1):
        return None
    sums: dict[str, dict[float, list[float]]] = {}
    for r in records:
        if (r["split"] == ns["split"] and r["task"] == ns["task"] and r["window"] == cfg["window"]
                and r["seed"] in ns["seeds"] and r["predictor"] in ns["predictors"] and r.get("metrics")
                and r.get("status", "ok") == "ok"):
            sums.setdefault(r["predictor"], {}).setdefault(r["noise_scale"], []).append(
                r["metrics"]["all"]["sum_mae"])
    per = {s: float(np.mean(v)) for s, v in sums.get("persistence", {}).items()}
    if not per:
        return None
    parts = []
    for name, by_s in sorted(sums.items()):
        if name == "persistence":
            continue
        wins = [s for s in sorted(by_s) if s in per and np.mean(by_s[s]) < per[s]]
        parts.append(f"{name} " + (f"below persistence at noise x{', x'.join(f'{s:g}' for s in wins)}"
                                   if wins else "never below persistence"))
    return (f"Noise sweep ({ns['split']}, {ns['task']}, seeds {ns['seeds']}, converged units only; "
            "persistence " + ", ".join(f"x{s:g}: {v:.2f} Nm" for s, v in sorted(per.items())) + "): "
            + "; ".join(parts) + ".")
