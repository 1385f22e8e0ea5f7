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

Every column holds float numbers (integers and decimals are converted): boolean, date/time stamp, text and nested
Parquet columns are refused -- time must be float seconds. A CSV may start with a UTF-8 byte-order mark (stripped).

The robot is ``identification.urdf.from_urdf(urdf, drive_gain=gains)``; its limits (URDF ``<limit>`` tags) are
checked on every row. The real CURA6 release is read through this schema once converted to it.

Bad input raises :class:`~benchmark.data.schema.BadInputError` naming file, row (1-based line of the file; the
header is line 1 of a CSV) and field: malformed or truncated rows, wrong column counts, unparsable values, NaN/inf,
non-monotonic or duplicated time, values past the robot's limits. ``repair=True`` drops those rows and reports each
of them. Whole-file problems no repair can fix raise it too, naming the file and the column: a directory or
unreadable (corrupt, truncated, empty) Parquet file, a missing, duplicated or incomplete column group, joint columns
beyond the robot's joint count (``q7`` for a 6-joint URDF), a column of the wrong type, a drive gain that is not a
finite number > 0 [Nm/A].
"""

from __future__ import annotations

import os
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from benchmark.data.schema import (
    BadInputError,
    Clip,
    ClipMeta,
    Defect,
    RepairReport,
    check_bounds,
    check_continuity,
    check_drive_gains,
    check_finite,
    check_time,
    check_time_unit,
    raise_or_repair,
)

if TYPE_CHECKING:
    import pyarrow as pa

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


#: every column-type refusal says this (time stamps in ms or dates would otherwise be read as seconds)
FLOAT_COLUMNS_HINT = ("every column must hold float numbers: time must be float seconds [s] (not a date/time "
                      "stamp), the other signals floats in their schema units (no booleans, no text)")


def require_file(path: str | os.PathLike, what: str = "data file") -> Path:
    """``path`` as a :class:`Path` if it is a regular file.

    Raises :class:`FileNotFoundError` when nothing is there, :class:`BadInputError` when it is a directory or
    another non-regular file (``what`` says what was expected, e.g. ``"URDF file"``).
    """
    path = Path(path)
    if path.is_dir():
        raise BadInputError(f"{path}: is a directory, expected a {what}")
    if not path.exists():
        raise FileNotFoundError(f"{what} not found: {path}")
    if not path.is_file():
        raise BadInputError(f"{path}: is not a regular file, expected a {what}")
    return path


def check_unique_names(file: str, names: Sequence[str], where: str = "the header (line 1)") -> None:
    """:class:`BadInputError` naming every empty or duplicated column name and its 1-based column positions."""
    empty = [k + 1 for k, s in enumerate(names) if not s]
    if empty:
        raise BadInputError(f"{file}: empty column name(s) in {where} at column(s) {empty}; every column needs a "
                            "name (schema: t, q1..qn, qd1..qdn, i1..in and/or tau1..taun)")
    counts = Counter(names)
    dups = [s for s in counts if counts[s] > 1]
    if dups:
        where_cols = "; ".join(f"{s!r} at columns {[k + 1 for k, x in enumerate(names) if x == s]}" for s in dups)
        raise BadInputError(f"{file}: duplicated column name(s) {dups} in {where}: {where_cols}; each column must "
                            "appear once")


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _refuse_non_numeric_columns(file: str, names: Sequence[str], rows: np.ndarray, defects: Sequence[Defect],
                                reason: str = "not a number") -> None:
    """A column none of whose well-formed rows (>= 2) holds a number is the wrong type: no repair can fix it."""
    short = {d.row for d in defects if d.field == "<row>"}
    n_ok = int(np.sum(~np.isin(rows, np.asarray(sorted(short), dtype=np.int64))))
    if n_ok < 2:
        return
    by_col: dict[str, list[Defect]] = {}
    for d in defects:
        if d.field != "<row>" and d.reason.startswith(reason):
            by_col.setdefault(d.field, []).append(d)
    for c, name in enumerate(names):
        ds = by_col.get(name, [])
        if len(ds) >= n_ok:
            raise BadInputError(f"{file}: column {name!r} (column {c + 1}) holds no number in any of its {n_ok} "
                                f"rows (row {ds[0].row}: {ds[0].value}); {FLOAT_COLUMNS_HINT}", ds)


def _count_lines(path: Path, block: int = 1 << 24) -> int:
    """Lines of a file: its newline characters, plus one for a last line without one."""
    count, last = 0, b"\n"
    with open(path, "rb") as fh:
        while buf := fh.read(block):
            count += buf.count(b"\n")
            last = buf[-1:]
    return count + (last != b"\n")


def _read_csv_fast(path: Path) -> tuple[list[str], np.ndarray, np.ndarray, list[Defect]] | None:
    """:func:`read_csv_rows` of a clean file (header on line 1, then only well-formed rows of finite or infinite
    numbers) with ``pyarrow.csv``, ~50x faster than the row-by-row parser; None for any other file, which the
    row-by-row parser then reads (and reports on) as before.

    It gives the same names, numbers (both parsers round correctly) and row numbers (line ``k + 2`` for data row
    ``k``): it declines a header the row parser would refuse or read differently, a file with a blank line (the row
    parser skips it, shifting the row numbers; ``ignore_empty_lines=False`` makes it a parse error here), quoted
    fields, any field ``float()`` would not parse alike (``pyarrow`` refuses ``1_000`` and non-ASCII digits; NaN
    results are declined, so ``nan(1)``, which only ``pyarrow`` takes, never passes) and an empty table.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    with open(path, "rb") as fh:
        first = fh.readline()
    try:
        line = first.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None
    if not line.strip() or len(line.splitlines()) != 1:
        return None
    names = [s.strip() for s in line.strip().split(",")]
    if all(_is_number(s) for s in names) or not all(names) or len(set(names)) != len(names):
        return None  # the row parser raises the documented error
    n_rows = _count_lines(path) - 1
    if n_rows < 1:
        return None
    data = np.empty((n_rows, len(names)), order="F")  # filled column by column, batch by batch
    r = 0
    try:  # streamed: only one batch (~1 MB of text) besides ``data`` is held at a time
        reader = pacsv.open_csv(
            path,
            read_options=pacsv.ReadOptions(skip_rows=1, column_names=names),
            parse_options=pacsv.ParseOptions(delimiter=",", quote_char=False, double_quote=False, escape_char=False,
                                             newlines_in_values=False, ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(column_types={k: pa.float64() for k in names}, null_values=[],
                                                 strings_can_be_null=False, quoted_strings_can_be_null=False,
                                                 include_columns=names),
            memory_pool=pa.system_memory_pool())
        for batch in reader:
            k = batch.num_rows
            if batch.num_columns != len(names) or r + k > n_rows:
                return None
            for c in range(len(names)):
                col = batch.column(c)
                if col.null_count:
                    return None
                data[r:r + k, c] = col.to_numpy(zero_copy_only=False)
            r += k
    except (pa.ArrowException, OSError, ValueError):
        return None
    if r != n_rows or np.isnan(data).any():
        return None
    return names, data, np.arange(2, n_rows + 2, dtype=np.int64), []


def read_csv_rows(path: str | os.PathLike, names: Sequence[str] | None = None, header: bool = True,
                  n_cols: Sequence[int] | None = None, column_names: Mapping[int, Sequence[str]] | None = None,
                  ) -> tuple[list[str], np.ndarray, np.ndarray, list[Defect]]:
    """Parse a comma-separated numeric file row by row.

    Returns ``(names, data (R, C), row_numbers (R,), defects)``; rows with a wrong field count or an unparsable
    field are reported as defects and filled with NaN (so that repair can drop them). With ``header`` the first
    non-blank line gives ``names`` (empty or duplicated names are refused). Else ``names`` must be given, or the
    width is the most common field count among the accepted widths ``n_cols`` (default: the keys of
    ``column_names``, which maps each accepted width to its column names; without either, the most common count)
    -- so a bad first line is one bad row like any other. Without ``column_names`` the columns are ``c0, c1, ...``.
    A leading UTF-8 byte-order mark is stripped; blank lines are skipped. A column with no number in any
    well-formed row is refused as a whole (wrong type: dates, booleans, text).
    """
    path = require_file(path)
    file = str(path)
    if header and names is None:
        fast = _read_csv_fast(path)
        if fast is not None:
            return fast
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        lines = fh.read().splitlines()
    nonblank = [k for k, line in enumerate(lines) if line.strip()]
    start = 0
    if header:
        if not nonblank:
            raise BadInputError(f"{file}: empty file (no header line)")
        h = nonblank[0]
        names = [s.strip() for s in lines[h].split(",")]
        if all(_is_number(s) for s in names):
            raise BadInputError(f"{file}: line {h + 1} is not a header (it holds only numbers: "
                                f"{lines[h].strip()[:60]!r}); expected a header line naming the columns")
        check_unique_names(file, names, where=f"the header (line {h + 1})")
        start = h + 1
    if names is None:
        names = _headerless_names(file, lines, nonblank, n_cols, column_names)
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
            row_defects = []
            for c, s in enumerate(parts):
                try:
                    vals[c] = float(s)
                except ValueError:
                    why = "not a number" + (": time must be float seconds [s]" if names[c] == "t" else "")
                    row_defects.append(Defect(file, rowno, names[c], repr(s[:30]), why))
            if not header and ln == nonblank[0] and len(row_defects) == C:
                row_defects = [Defect(file, rowno, "<row>", repr(line[:30]),
                                      "not a number in any field (a header line? this format has no header)")]
            defects += row_defects
        rows.append(rowno)
        data.append(vals)
    arr = np.array(data, dtype=float).reshape(len(data), C)
    row_numbers = np.asarray(rows, dtype=np.int64)
    _refuse_non_numeric_columns(file, names, row_numbers, defects)
    return names, arr, row_numbers, defects


def _headerless_names(file: str, lines: list[str], nonblank: list[int], n_cols: Sequence[int] | None,
                      column_names: Mapping[int, Sequence[str]] | None) -> list[str]:
    """The column names of a file without a header (:func:`read_csv_rows`): the most common field count among the
    accepted widths (the first such row breaks ties), named by ``column_names`` or ``c0, c1, ...``."""
    if not nonblank:
        raise BadInputError(f"{file}: empty file")
    widths = [len(lines[k].split(",")) for k in nonblank]
    accepted = sorted(n_cols if n_cols is not None else (column_names or {}))
    counts = Counter(w for w in widths if not accepted or w in accepted)
    if not counts:
        raise BadInputError(f"{file}: row {nonblank[0] + 1} has {widths[0]} fields; expected one of "
                            f"{accepted} (no row of the file has an accepted field count)",
                            [Defect(file, nonblank[0] + 1, "<row>", str(widths[0]),
                                    f"expected {accepted} fields")])
    width = max(counts, key=lambda w: (counts[w], -widths.index(w)))
    if column_names is not None and width in column_names:
        return list(column_names[width])
    return [f"c{k}" for k in range(width)]


def validate_signals(file: str, rows: np.ndarray, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                     limits: Limits, current: np.ndarray | None = None, tau: np.ndarray | None = None,
                     extra: dict[str, np.ndarray] | None = None, pre: Sequence[Defect] = (),
                     max_gap: float | None = MAX_GAP_S, continuity: bool = True) -> list[Defect]:
    """All defects of a clip's rows: ``pre`` (parse errors), NaN/inf, limits, time order, position continuity.

    Time and continuity are checked on the rows that passed the per-row checks, so one bad row is one defect.
    """
    n = q.shape[1]
    if max_gap is not None:
        check_time_unit(t, file, max_gap)  # stamps in ms would otherwise be a "jump forward" on every row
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


#: schema column names of joint signals: prefix + 1-based joint number
_JOINT_COLUMN = re.compile(r"^(q|qd|i|tau)(\d+)$")


def _cols(names: Sequence[str], prefix: str, n: int) -> list[int] | None:
    """Indices of ``prefix1..prefixn`` in ``names``, or None if any is missing."""
    idx = []
    for j in range(n):
        key = f"{prefix}{j + 1}"
        if key not in names:
            return None
        idx.append(list(names).index(key))
    return idx


def _parquet_column(file: str, name: str, col: pa.ChunkedArray, n_rows: int) -> tuple[np.ndarray, list[Defect]]:
    """One Parquet column as float64 (R,) and its per-row defects (null or unparsable values).

    Integers, floats and decimals convert; text is parsed value by value like a CSV field; booleans, date/time
    stamps, durations, binary and nested types are refused with :class:`BadInputError` naming the column.
    """
    import pyarrow as pa

    typ = col.type
    if pa.types.is_dictionary(typ):
        col, typ = col.cast(typ.value_type), typ.value_type
    rows = np.arange(1, n_rows + 1)
    if pa.types.is_integer(typ) or pa.types.is_floating(typ) or pa.types.is_decimal(typ):
        if not col.null_count:
            return np.asarray(col.to_numpy(), dtype=float), []
        vals = col.to_pylist()
        out = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
        return out, [Defect(file, int(rows[r]), name, "null", "missing value") for r, v in enumerate(vals) if v is None]
    is_string_view = getattr(pa.types, "is_string_view", lambda _: False)  # pyarrow >= 16
    if pa.types.is_string(typ) or pa.types.is_large_string(typ) or is_string_view(typ):
        out = np.full(n_rows, np.nan)
        defects = []
        for r, v in enumerate(col.to_pylist()):
            if v is None:
                defects.append(Defect(file, int(rows[r]), name, "null", "missing value"))
                continue
            try:
                out[r] = float(v)
            except ValueError:
                why = "not a number" + (": time must be float seconds [s]" if name == "t" else "")
                defects.append(Defect(file, int(rows[r]), name, repr(v[:30]), f"{why} (text column {typ})"))
        return out, defects
    if pa.types.is_boolean(typ):
        kind = "a boolean"
    elif (pa.types.is_timestamp(typ) or pa.types.is_date(typ) or pa.types.is_time(typ)
          or pa.types.is_duration(typ) or pa.types.is_interval(typ)):
        kind = "a date/time stamp"
    elif pa.types.is_null(typ):
        kind = "an all-null"
    else:
        kind = "a non-numeric"
    raise BadInputError(f"{file}: column {name!r} has type {typ} ({kind} column); {FLOAT_COLUMNS_HINT}")


def read_parquet_columns(path: str | os.PathLike) -> tuple[list[str], np.ndarray, np.ndarray, list[Defect]]:
    """Read a Parquet table: ``(names, data (R, C) float64, row_numbers 1..R, defects)`` like :func:`read_csv_rows`.

    A file pyarrow cannot read (corrupt, truncated, empty, not Parquet) raises :class:`BadInputError` naming it,
    as do a table without columns, duplicated column names and columns of a non-numeric type.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = require_file(path, "Parquet file")
    file = str(path)
    try:
        table = pq.ParquetFile(path).read()
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise BadInputError(f"{file}: not a readable Parquet file (corrupt, truncated or empty?): {exc}") from exc
    names = [str(c) for c in table.column_names]
    if not names:
        raise BadInputError(f"{file}: Parquet table has no columns; expected t, q1..qn, qd1..qdn, i1..in "
                            "and/or tau1..taun")
    check_unique_names(file, names, where="the Parquet schema")
    R = table.num_rows
    cols, defects = [], []
    for c, name in enumerate(names):
        arr, ds = _parquet_column(file, name, table.column(c), R)
        cols.append(arr)
        defects += ds
    data = np.column_stack(cols) if R else np.zeros((0, len(names)))
    rows = np.arange(1, R + 1, dtype=np.int64)
    _refuse_non_numeric_columns(file, names, rows, defects)
    return names, data, rows, defects


def check_columns(file: str, names: Sequence[str], n: int, robot_name: str = "", joints: str = "") -> None:
    """Schema columns for an ``n``-joint robot: :class:`BadInputError` naming the offending columns.

    Refused: joint columns numbered beyond ``n`` (or 0) -- the data is of another arm, or the URDF the wrong one;
    a current or torque group present only in part; missing ``t``, ``q1..qn``, ``qd1..qdn`` (each missing column
    named) or both of ``i1..in`` / ``tau1..taun``. ``joints`` (:meth:`identification.robot.RobotModel.describe_joints`)
    names the robot's joints and the joints locked when loading it, so a count mismatch says where it comes from.
    """
    robot = f"robot {robot_name!r}" if robot_name else "the robot"
    if joints:
        robot += f" ({joints})"
    schema = f"schema: t, q1..q{n}, qd1..qd{n}, i1..i{n} and/or tau1..tau{n}"
    beyond = [s for s in names if (m := _JOINT_COLUMN.match(s)) and not 1 <= int(m.group(2)) <= n]
    if beyond:
        raise BadInputError(f"{file}: column(s) {beyond} name joint(s) beyond the {n} joints of {robot} (its URDF); "
                            f"expected joints 1..{n} ({schema}) -- is this data from another arm, or the URDF the "
                            "wrong one?")
    present = set(names)
    for prefix, what in (("i", "current"), ("tau", "torque")):
        have = [f"{prefix}{j + 1}" for j in range(n) if f"{prefix}{j + 1}" in present]
        if have and len(have) < n:
            lack = [f"{prefix}{j + 1}" for j in range(n) if f"{prefix}{j + 1}" not in present]
            raise BadInputError(f"{file}: {what} columns incomplete: {have} present, {lack} missing for the {n} "
                                f"joints of {robot} ({schema})")
    missing = ([] if "t" in present else ["t"]) + [f"{p}{j + 1}" for p in ("q", "qd") for j in range(n)
                                                   if f"{p}{j + 1}" not in present]
    if _cols(names, "i", n) is None and _cols(names, "tau", n) is None:
        missing.append(f"i1..i{n} or tau1..tau{n}")
    if missing:
        raise BadInputError(f"{file}: missing column(s) {missing} for a {n}-joint robot; columns are {list(names)} "
                            f"({schema})")


def too_few_rows(file: str, n_rows: int, report: RepairReport) -> BadInputError:
    """The error for a file with fewer than 2 usable rows (after ``repair`` dropped ``report.dropped_rows``)."""
    first = f"; first defect: {report.defects[0]}" if report.defects else ""
    return BadInputError(f"{file}: fewer than 2 usable rows ({n_rows} data row(s), {len(report.dropped_rows)} "
                         f"dropped as bad){first}", report.defects)


def load_table(path: str | os.PathLike, robot, repair: bool = False, meta: ClipMeta | None = None
               ) -> tuple[Clip, RepairReport]:
    """Load one clip in the generic schema (CSV with header, or ``.parquet``) for ``robot`` (a ``RobotModel``).

    The robot's drive gains [Nm/A] must be finite and > 0 (:func:`~benchmark.data.schema.check_drive_gains`).
    """
    path = Path(path)
    file = str(path)
    n = robot.n
    gain = check_drive_gains(robot.drive_gain, n, file)
    if path.suffix.lower() in (".parquet", ".pq"):
        names, data, rows, pre = read_parquet_columns(path)
    else:
        names, data, rows, pre = read_csv_rows(path, header=True)
    check_columns(file, names, n, getattr(robot, "name", ""),
                  joints=robot.describe_joints() if hasattr(robot, "describe_joints") else "")
    required = {"t": [names.index("t")], "q": _cols(names, "q", n), "qd": _cols(names, "qd", n)}
    cur_idx, tau_idx = _cols(names, "i", n), _cols(names, "tau", n)
    ti = required["t"][0]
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
        raise too_few_rows(file, len(rows), report)
    if cur is not None and tau is None:
        tau = cur * gain
    meta = meta or ClipMeta(robot=robot.name, name=path.stem, source=file)
    meta.extra.setdefault("dropped_rows", report.dropped_rows)
    clip = Clip(t=t[keep].copy(), q=q[keep].copy(), qd=qd[keep].copy(), meta=meta,
                current=None if cur is None else cur[keep].copy(), tau=tau[keep].copy(),
                extra={k: v[keep].copy() for k, v in extra_cols.items()})
    return clip, report


def load_generic(data_path: str | os.PathLike, urdf: str | os.PathLike, gains: Sequence[float] | None = None,
                 repair: bool = False, payload_kg: float | None = None, role: str = "train") -> Clip:
    """One clip in the generic schema for the arm of ``urdf`` with drive ``gains`` [Nm/A] (default 1; each finite
    and > 0)."""
    from identification.urdf import from_urdf

    require_file(urdf, "URDF file")
    robot = from_urdf(urdf, drive_gain=gains)
    meta = ClipMeta(robot=robot.name, name=re.sub(r"\W+", "_", Path(data_path).stem), payload_kg=payload_kg,
                    role=role, source=str(data_path))
    clip, _ = load_table(data_path, robot, repair=repair, meta=meta)
    return clip
