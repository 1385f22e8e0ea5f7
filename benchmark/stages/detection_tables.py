"""The detection tables: display rows of a detection result (:func:`table_row`, :func:`push_row`) and their files."""

from __future__ import annotations

import math
from pathlib import Path


# --- rows -------------------------------------------------------------------------------------------------------
def _fmt(x, nd: int = 0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}"


def matched_point(roc_: dict, max_rate: float) -> tuple[float | None, float | None]:
    """``(detection [%], delay median [ms])`` of the ROC point with the highest detection among those whose
    *measured* test false-alarm rate is ``<= max_rate`` [1/h]; ``(None, None)`` when there is none."""
    from benchmark.detection.detector import MAX_ALARM_TIME_PCT

    best = None
    on = roc_.get("alarm_time_pct") or [0.0] * len(roc_["detection_pct"])
    for fa, det, dl, a in zip(roc_["false_alarms_per_h"], roc_["detection_pct"], roc_["delay_median_ms"], on):
        if fa is None or det is None or a is None or a > MAX_ALARM_TIME_PCT:
            continue
        if fa <= max_rate + 1e-9 and (best is None or det > best[0]):
            best = (det, dl)
    return best if best is not None else (None, None)


def table_row(name: str, det: dict, n_joints: int, sum_mae: float | None = None, kind: str = "predictor",
              matched_rate: float | None = None, note: str = "") -> dict:
    """One display row of a detection table from a detection result; ``matched_rate`` [1/h]: also the ROC point at
    a measured test false-alarm rate of at most this (:func:`matched_point`)."""
    row = {"detector": name, "kind": kind}
    if det.get("status") != "ok":
        row["note"] = f"failed: {det.get('failure', '?')}"
        return row
    a, imp, sus = det["all"], det["impulse"], det["sustained"]
    row.update({"sum MAE [Nm]": _fmt(sum_mae, 2), "delay median [ms]": _fmt(a["delay_median_ms"]),
                "delay p90 [ms]": _fmt(a["delay_p90_ms"]), "missed [%]": _fmt(a["missed_pct"]),
                "missed impulse [%]": _fmt(imp["missed_pct"]), "missed push [%]": _fmt(sus["missed_pct"]),
                "push coverage [%]": _fmt(sus["coverage_pct"]), "false alarms/h": _fmt(det["false_alarms_per_h"], 1),
                "thresholds": det["thresholds"]["method"]})
    if matched_rate is not None:
        d, dl = matched_point(det["roc"], matched_rate)
        row[f"detected @ <= {matched_rate:.3g} FA/h measured [%]"] = _fmt(d)
        row["its delay median [ms]"] = _fmt(dl)
    for j in range(n_joints):
        row[f"min J{j + 1} [Nm]"] = _fmt(det["smallest_reliable_nm"][j], 1)
    row["note"] = note
    return row


def push_row(name: str, det: dict | None, kind: str) -> dict:
    row = {"detector": name, "kind": kind}
    if det is None or det.get("status", "ok") != "ok" or "per_episode" not in det:
        row["note"] = "failed: " + str((det or {}).get("failure", "no result"))
        return row
    row.update({"detected": f"{det['detected']}/{det['n']}", "delay median [ms]": _fmt(det["delay_median_ms"]),
                "delay p90 [ms]": _fmt(det["delay_p90_ms"]), "false alarms": str(det["false_alarms"]),
                "free time [s]": _fmt(det["free_hours"] * 3600.0, 1), "note": ""})
    return row


def _write(df, stem: Path, caption: str) -> list[str]:
    from benchmark import tables as tables_mod
    from identification.files import atomic_write_text

    stem.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stem.with_suffix(".csv"), df.to_csv(index=False))
    atomic_write_text(stem.with_suffix(".md"), f"**{caption}**\n\n" + tables_mod.to_markdown(df))
    return [str(stem.with_suffix(".csv")), str(stem.with_suffix(".md"))]
