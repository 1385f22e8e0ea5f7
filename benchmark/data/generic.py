"""Generic loader: any serial arm from a CSV or Parquet table + a URDF + drive gains.

Schema (documented here and in the README)
------------------------------------------
One file = one clip. Columns (CSV with a header line, or Parquet), ``n`` = number of joints in the URDF:

* ``t`` [s] strictly increasing (need not start at 0 nor be uniform);
* ``q1..qn`` joint (motor-side, divided by the gear ratio) position [rad];
* ``qd1..qn`` feedback velocity [rad/s];
* ``i1..in`` motor current [A] and/or ``tau1..taun`` joint torque [Nm] -- at least one of the two; with current
  only, torque is ``drive_gain * current`` (:func:`benchmark.data.preprocess.torque_from_current`);
* any other column is kept in ``clip.extra`` under its own name (numeric columns only).

The robot is ``identification.robot.from_urdf(urdf, drive_gain=gains)``; its limits (URDF ``<limit>`` tags) are
checked on every row. The real CURA6 release is read through this schema once converted to it.

Bad input raises :class:`~benchmark.data.schema.BadInputError` naming file, row (1-based line of the file; the
header is line 1 of a CSV) and field: malformed or truncated rows, wrong column counts, NaN/inf, non-monotonic or
duplicated time, values past the robot's limits. ``repair=True`` drops those rows and reports each of them.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.data.schema import (
    BadInputError,
    Clip,
    ClipMeta,
    Defect,
    RepairReport,
    check_bounds,
    check_continuity,
    check_finite,
    check_time,
    raise_or_repair,
)

#: tolerance on the limits: velocity/torque may exceed the nominal limit by this factor before a row is rejected
LIMIT_FACTOR = 1.25
POSITION_TOL = 1e-3  # rad beyond the position limits
MAX_GAP_S = 1.0  # s; a larger forward jump of the time stamp is a defect


@dataclass(frozen=True)
class Limits:
    """Per-joint acceptance limits for loaded data (already including the tolerances)."""

    q_min: np.ndarray  # rad
    q_max: np.ndarray  # rad
    qd_max: np.ndarray  # rad/s
    current_max: np.ndarray | None = None  # A
    tau_max: np.ndarray | None = None  # Nm

    @classmethod
    def of_robot(cls, robot, factor: float = LIMIT_FACTOR, q_tol: float = POSITION_TOL) -> Limits:
        """Limits of a ``RobotModel``: positions +- ``q_tol``, velocity and torque x ``factor``."""
        gain = np.asarray(robot.drive_gain, float)
        tau = np.asarray(robot.tau_max, float) * factor
        return cls(q_min=np.asarray(robot.q_min) - q_tol, q_max=np.asarray(robot.q_max) + q_tol,
                   qd_max=np.asarray(robot.qd_max) * factor, current_max=tau / gain, tau_max=tau)


def read_csv_rows(path: str | os.PathLike, names: Sequence[str] | None = None, header: bool = True,
                  n_cols: Sequence[int] | None = None) -> tuple[list[str], np.ndarray, np.ndarray, list[Defect]]:
    """Parse a comma-separated numeric file row by row.

    Returns ``(names, data (R, C), row_numbers (R,), defects)``; rows with a wrong field count or an unparsable
    field are reported as defects and filled with NaN (so that repair can drop them). With ``header`` the first
    line gives ``names``; else ``names`` must be given or the width is taken from ``n_cols`` (accepted widths).
    Blank lines are skipped.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"data file not found: {path}")
    file = str(path)
    with open(path, encoding="utf-8", errors="replace") as fh:
        lines = fh.read().splitlines()
    start = 0
    if header:
        if not lines:
            raise BadInputError(f"{file}: empty file (no header line)")
        names = [s.strip() for s in lines[0].split(",")]
        start = 1
    if names is None:
        if not lines:
            raise BadInputError(f"{file}: empty file")
        width = len(lines[0].split(","))
        if n_cols is not None and width not in n_cols:
            raise BadInputError(f"{file}: row 1 has {width} fields; expected one of {sorted(n_cols)}",
                                [Defect(file, 1, "<row>", str(width), f"expected {sorted(n_cols)} fields")])
        names = [f"c{k}" for k in range(width)]
    names = list(names)
    C = len(names)
    rows, data, defects = [], [], []
    for ln in range(start, len(lines)):
        line = lines[ln].strip()
        if not line:
            continue
        parts = line.split(",")
        rowno = ln + 1
        vals = np.full(C, np.nan)
        if len(parts) != C:
            what = "truncated row" if len(parts) < C else "too many fields"
            defects.append(Defect(file, rowno, "<row>", f"{len(parts)} fields", f"{what}: expected {C} fields"))
        else:
            for c, s in enumerate(parts):
                try:
                    vals[c] = float(s)
                except ValueError:
                    defects.append(Defect(file, rowno, names[c], repr(s[:30]), "not a number"))
        rows.append(rowno)
        data.append(vals)
    arr = np.array(data, dtype=float).reshape(len(data), C)
    return names, arr, np.asarray(rows, dtype=np.int64), defects


def validate_signals(file: str, rows: np.ndarray, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                     limits: Limits, current: np.ndarray | None = None, tau: np.ndarray | None = None,
                     extra: dict[str, np.ndarray] | None = None, pre: Sequence[Defect] = (),
                     max_gap: float | None = MAX_GAP_S, continuity: bool = True) -> list[Defect]:
    """All defects of a clip's rows: ``pre`` (parse errors), NaN/inf, limits, time order, position continuity.

    Time and continuity are checked on the rows that passed the per-row checks, so one bad row is one defect.
    """
    n = q.shape[1]
    defects = list(pre)
    jn = [f"{p}{j + 1}" for p in ("q",) for j in range(n)]
    groups = [("t", t[:, None], ["t"]), ("q", q, jn), ("qd", qd, [f"qd{j + 1}" for j in range(n)])]
    if current is not None:
        groups.append(("i", current, [f"i{j + 1}" for j in range(n)]))
    if tau is not None:
        groups.append(("tau", tau, [f"tau{j + 1}" for j in range(n)]))
    for name, arr in (extra or {}).items():
        a = arr if arr.ndim == 2 else arr[:, None]
        groups.append((name, a, [f"{name}{j + 1}" for j in range(a.shape[1])] if a.shape[1] > 1 else [name]))
    parsed_bad = {d.row for d in pre}
    valid = ~np.isin(rows, np.asarray(sorted(parsed_bad), dtype=np.int64))
    for _, arr, names in groups:
        defects += check_finite(arr[valid], names, rows[valid], file)
    defects += check_bounds(q[valid], jn, rows[valid], file, limits.q_min, limits.q_max, "position limit")
    defects += check_bounds(qd[valid], groups[2][2], rows[valid], file, -limits.qd_max, limits.qd_max,
                            "velocity limit")
    if current is not None and limits.current_max is not None:
        defects += check_bounds(current[valid], [f"i{j + 1}" for j in range(n)], rows[valid], file,
                                -limits.current_max, limits.current_max, "current limit")
    if tau is not None and limits.tau_max is not None:
        defects += check_bounds(tau[valid], [f"tau{j + 1}" for j in range(n)], rows[valid], file,
                                -limits.tau_max, limits.tau_max, "torque limit")
    bad_rows = {d.row for d in defects}
    ok = ~np.isin(rows, np.asarray(sorted(bad_rows), dtype=np.int64))
    defects += check_time(t[ok], rows[ok], file, max_gap=max_gap)
    if continuity:
        bad_rows = {d.row for d in defects}
        ok = ~np.isin(rows, np.asarray(sorted(bad_rows), dtype=np.int64))
        defects += check_continuity(t[ok], q[ok], rows[ok], file, jn, limits.qd_max)
    return defects


def _cols(names: Sequence[str], prefix: str, n: int) -> list[int] | None:
    idx = []
    for j in range(n):
        key = f"{prefix}{j + 1}"
        if key not in names:
            return None
        idx.append(list(names).index(key))
    return idx


def load_table(path: str | os.PathLike, robot, repair: bool = False, meta: ClipMeta | None = None
               ) -> tuple[Clip, RepairReport]:
    """Load one clip in the generic schema (CSV with header, or ``.parquet``) for ``robot`` (a ``RobotModel``)."""
    path = Path(path)
    file = str(path)
    n = robot.n
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow.parquet as pq

        if not path.is_file():
            raise FileNotFoundError(f"data file not found: {path}")
        table = pq.read_table(path)
        names = list(table.column_names)
        try:
            data = np.column_stack([np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=float)
                                    for c in names])
        except (ValueError, TypeError) as exc:
            raise BadInputError(f"{file}: non-numeric column ({exc})") from exc
        rows = np.arange(1, data.shape[0] + 1, dtype=np.int64)
        pre: list[Defect] = []
    else:
        names, data, rows, pre = read_csv_rows(path, header=True)
    required = {"t": ["t"] if "t" in names else None, "q": _cols(names, "q", n), "qd": _cols(names, "qd", n)}
    missing = [k for k, v in required.items() if v is None]
    cur_idx, tau_idx = _cols(names, "i", n), _cols(names, "tau", n)
    if cur_idx is None and tau_idx is None:
        missing.append(f"i1..i{n} or tau1..tau{n}")
    if missing:
        raise BadInputError(f"{file}: missing column(s) {missing} for a {n}-joint robot; columns are {names} "
                            f"(schema: t, q1..q{n}, qd1..qd{n}, i1..i{n} and/or tau1..tau{n})")
    ti = names.index("t")
    t = data[:, ti]
    q = data[:, required["q"]]
    qd = data[:, required["qd"]]
    cur = data[:, cur_idx] if cur_idx is not None else None
    tau = data[:, tau_idx] if tau_idx is not None else None
    used = {ti, *required["q"], *required["qd"], *(cur_idx or []), *(tau_idx or [])}
    extra_cols = {names[c]: data[:, c] for c in range(len(names)) if c not in used}
    limits = Limits.of_robot(robot)
    defects = validate_signals(file, rows, t, q, qd, limits, current=cur, tau=tau, extra=extra_cols, pre=pre)
    keep, report = raise_or_repair(defects, len(rows), rows, file, repair)
    if keep.sum() < 2:
        raise BadInputError(f"{file}: fewer than 2 usable rows")
    if cur is not None and tau is None:
        tau = cur * np.asarray(robot.drive_gain, float)
    meta = meta or ClipMeta(robot=robot.name, name=path.stem, source=file)
    meta.extra.setdefault("dropped_rows", report.dropped_rows)
    clip = Clip(t=t[keep].copy(), q=q[keep].copy(), qd=qd[keep].copy(), meta=meta,
                current=None if cur is None else cur[keep].copy(), tau=tau[keep].copy(),
                extra={k: v[keep].copy() for k, v in extra_cols.items()})
    return clip, report


def load_generic(data_path: str | os.PathLike, urdf: str | os.PathLike, gains: Sequence[float] | None = None,
                 repair: bool = False, payload_kg: float | None = None, role: str = "train") -> Clip:
    """One clip in the generic schema for the arm of ``urdf`` with drive ``gains`` [Nm/A] (default 1)."""
    from identification.robot import from_urdf

    robot = from_urdf(urdf, drive_gain=gains)
    meta = ClipMeta(robot=robot.name, name=re.sub(r"\W+", "_", Path(data_path).stem), payload_kg=payload_kg,
                    role=role, source=str(data_path))
    clip, _ = load_table(data_path, robot, repair=repair, meta=meta)
    return clip
