"""Bad input of the loaders (generic CSV/Parquet + URDF, UR10e files): each case is refused with the project's
:class:`BadInputError` naming the file, the row or column and what was expected -- or, for a UTF-8 byte-order mark
and a bad first line under ``repair=True``, read correctly. Every bad file is built here, in ``tmp_path``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from benchmark.data.generic import load_generic, load_table
from benchmark.data.schema import BadInputError
from benchmark.data.ur10e import (
    COLUMNS_19,
    COLUMNS_31,
    UR10E_DRIVE_GAINS,
    list_files,
    load_ur10e_csv,
    load_ur10e_csv_report,
)
from identification.cura6 import cura6
from identification.urdf import from_urdf

N = 6
HEADER = ["t"] + [f"{p}{j}" for p in ("q", "qd", "i") for j in range(1, N + 1)]
GAINS = list(cura6().drive_gain)
BOM = b"\xef\xbb\xbf"


def _good_rows(T: int = 40) -> np.ndarray:
    """(T, 19) rows ``t, q1..q6, qd1..qd6, i1..i6`` well inside the CURA6 and UR10e limits; t from 0.5 s, 10 ms."""
    t = 0.5 + np.arange(T) * 0.01
    q = 0.1 * np.sin(np.outer(t, np.arange(1, N + 1)))
    qd = 0.1 * np.cos(np.outer(t, np.arange(1, N + 1))) * np.arange(1, N + 1)
    cur = 0.5 * np.sin(np.outer(t, np.ones(N)))
    return np.column_stack([t, q, qd, cur])


def _fmt_rows(a: np.ndarray) -> list[str]:
    return [",".join(f"{x:.6f}" for x in r) for r in a]


def _write(path: Path, rows: list[str], header: list[str] | None = HEADER) -> Path:
    lines = ([",".join(header)] if header else []) + rows
    path.write_text("\n".join(lines) + "\n")
    return path


def _set(rows: list[str], k: int, col: int, val: str) -> list[str]:
    parts = rows[k].split(",")
    parts[col] = val
    rows[k] = ",".join(parts)
    return rows


def _parquet(path: Path, columns: dict) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table(columns), path)
    return path


def _good_parquet_columns(a: np.ndarray | None = None) -> dict[str, np.ndarray]:
    a = _good_rows() if a is None else a
    return {h: a[:, k] for k, h in enumerate(HEADER)}


@pytest.fixture(scope="module")
def urdf(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("urdf") / "cura6.urdf"
    cura6().to_urdf(p)
    return p


def _raises(fn, *args, **kwargs) -> BadInputError:
    with pytest.raises(BadInputError) as exc:
        fn(*args, **kwargs)
    return exc.value


# --- joint columns beyond the URDF, duplicated / incomplete columns ----------------------------------------------
def test_generic_more_joint_columns_than_urdf_refused(tmp_path, urdf):
    a = _good_rows()
    extra = np.column_stack([a, a[:, 6], a[:, 12], a[:, 18]])  # q7, qd7, i7 copied from joint 6
    path = _write(tmp_path / "seven.csv", _fmt_rows(extra), header=HEADER + ["q7", "qd7", "i7"])
    for repair in (False, True):
        msg = str(_raises(load_generic, path, urdf, GAINS, repair=repair))
        assert str(path) in msg and "['q7', 'qd7', 'i7']" in msg and "6 joints" in msg and "q1..q6" in msg
    pq_path = _parquet(tmp_path / "seven.parquet", {**_good_parquet_columns(a), "tau7": a[:, 18]})
    msg = str(_raises(load_generic, pq_path, urdf, GAINS))
    assert str(pq_path) in msg and "['tau7']" in msg and "6 joints" in msg


def test_generic_incomplete_torque_columns_refused(tmp_path, urdf):
    a = _good_rows()
    path = _write(tmp_path / "part.csv", _fmt_rows(np.column_stack([a, a[:, 13:16]])),
                  header=HEADER + ["tau1", "tau2", "tau3"])
    msg = str(_raises(load_generic, path, urdf, GAINS))
    assert str(path) in msg and "torque columns incomplete" in msg and "['tau4', 'tau5', 'tau6'] missing" in msg


def test_generic_duplicated_header_column_refused(tmp_path, urdf):
    a = _good_rows()
    path = _write(tmp_path / "dup.csv", _fmt_rows(np.column_stack([a, a[:, 2]])), header=HEADER + ["q2"])
    err = _raises(load_generic, path, urdf, GAINS, repair=True)
    assert str(path) in str(err) and "duplicated column name(s) ['q2']" in str(err)
    assert "line 1" in str(err) and "columns [3, 20]" in str(err)

    import pyarrow as pa
    import pyarrow.parquet as pq

    pq_path = tmp_path / "dup.parquet"
    pq.write_table(pa.table([pa.array(a[:, k]) for k in range(19)] + [pa.array(a[:, 0])], names=HEADER + ["t"]),
                   pq_path)
    msg = str(_raises(load_generic, pq_path, urdf, GAINS))
    assert str(pq_path) in msg and "duplicated column name(s) ['t']" in msg and "columns [1, 20]" in msg


def test_generic_empty_header_name_refused(tmp_path, urdf):
    path = _write(tmp_path / "empty_name.csv", [r + ",1.0" for r in _fmt_rows(_good_rows())], header=HEADER + [""])
    msg = str(_raises(load_generic, path, urdf, GAINS))
    assert str(path) in msg and "empty column name(s)" in msg and "column(s) [20]" in msg


# --- UTF-8 byte-order mark ---------------------------------------------------------------------------------------
def test_utf8_bom_is_stripped(tmp_path, urdf):
    a = _good_rows()
    plain = _write(tmp_path / "plain.csv", _fmt_rows(a))
    bom = tmp_path / "bom.csv"
    bom.write_bytes(BOM + plain.read_bytes())
    clip, ref = load_generic(bom, urdf, GAINS), load_generic(plain, urdf, GAINS)
    assert len(clip) == 40
    np.testing.assert_array_equal(clip.t, ref.t)
    np.testing.assert_array_equal(clip.tau, ref.tau)

    ur = _write(tmp_path / "ur_plain.csv", _fmt_rows(a), header=None)
    ur_bom = tmp_path / "ur_bom.csv"
    ur_bom.write_bytes(BOM + ur.read_bytes())
    clip, rep = load_ur10e_csv_report(ur_bom)
    assert len(clip) == 40 and rep.dropped_rows == [] and clip.meta.extra["t0"] == pytest.approx(0.5)


# --- a directory where a file is expected ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["clip.csv", "clip.parquet"])
def test_directory_instead_of_data_file(tmp_path, urdf, name):
    d = tmp_path / name
    d.mkdir()
    msg = str(_raises(load_generic, d, urdf, GAINS))
    assert str(d) in msg and "is a directory, expected a" in msg and "file" in msg


def test_directory_instead_of_ur10e_file_or_urdf_and_file_instead_of_folder(tmp_path):
    d = tmp_path / "ur-20_01_17.csv"
    d.mkdir()
    msg = str(_raises(load_ur10e_csv, d, repair=True))
    assert str(d) in msg and "is a directory, expected a data file" in msg
    data = _write(tmp_path / "ok.csv", _fmt_rows(_good_rows()))
    urdf_dir = tmp_path / "robot.urdf"
    urdf_dir.mkdir()
    msg = str(_raises(load_generic, data, urdf_dir, GAINS))
    assert str(urdf_dir) in msg and "is a directory, expected a URDF file" in msg
    msg = str(_raises(list_files, data))
    assert str(data) in msg and "expected the UR10e data folder" in msg
    with pytest.raises(FileNotFoundError):  # nothing there at all stays FileNotFoundError
        load_ur10e_csv(tmp_path / "nope.csv")


# --- Parquet files that are corrupt, truncated or empty --------------------------------------------------------
def _good_parquet_bytes(tmp_path: Path) -> bytes:
    return _parquet(tmp_path / "src.parquet", _good_parquet_columns()).read_bytes()


def _corrupt_footer(b: bytes) -> bytes:
    """Overwrite the Thrift footer metadata (keeping its length and the PAR1 magic) with 0xff."""
    n = int.from_bytes(b[-8:-4], "little")
    return b[:-8 - n] + b"\xff" * n + b[-8:]


PARQUET_BREAKAGES = {
    "empty": lambda b: b"",
    "truncated": lambda b: b[: len(b) // 2],
    "truncated_tail": lambda b: b[:-3],
    "corrupt_footer": _corrupt_footer,
    "not_parquet": lambda b: b"t,q1\n0.0,0.1\n",
}


@pytest.mark.parametrize("kind", list(PARQUET_BREAKAGES))
def test_unreadable_parquet_named(tmp_path, urdf, kind):
    path = tmp_path / f"{kind}.parquet"
    path.write_bytes(PARQUET_BREAKAGES[kind](_good_parquet_bytes(tmp_path)))
    for repair in (False, True):
        err = _raises(load_generic, path, urdf, GAINS, repair=repair)
        assert str(path) in str(err) and "not a readable Parquet file" in str(err)
        assert isinstance(err.__cause__, Exception)  # the pyarrow error stays attached


def test_parquet_without_rows_or_columns_named(tmp_path, urdf):
    import pyarrow as pa
    import pyarrow.parquet as pq

    no_rows = _parquet(tmp_path / "no_rows.parquet", {h: np.zeros(0) for h in HEADER})
    msg = str(_raises(load_generic, no_rows, urdf, GAINS, repair=True))
    assert str(no_rows) in msg and "fewer than 2 usable rows (0 data row(s)" in msg
    no_cols = tmp_path / "no_cols.parquet"
    pq.write_table(pa.table({}), no_cols)
    msg = str(_raises(load_generic, no_cols, urdf, GAINS))
    assert str(no_cols) in msg and "no columns" in msg


# --- wrong dtype: text, nulls, booleans, time stamps ------------------------------------------------------------
def test_parquet_text_in_numeric_column_names_column_and_row(tmp_path, urdf):
    cols: dict = _good_parquet_columns()
    qd3 = [f"{x:.6f}" for x in cols["qd3"]]
    qd3[8] = "abc"  # data row 9
    cols["qd3"] = qd3
    path = _parquet(tmp_path / "text.parquet", cols)
    err = _raises(load_generic, path, urdf, GAINS)
    assert str(path) in str(err) and "row 9, field 'qd3'" in str(err) and "not a number" in str(err)
    assert [(d.row, d.field) for d in err.defects] == [(9, "qd3")]
    clip, rep = load_table(path, from_urdf(urdf, drive_gain=GAINS), repair=True)
    assert rep.dropped_rows == [9] and len(clip) == 39
    np.testing.assert_allclose(clip.qd[:, 2], np.delete(np.round(_good_rows()[:, 9], 6), 8))


def test_parquet_null_value_names_column_and_row(tmp_path, urdf):
    import pyarrow as pa

    cols: dict = _good_parquet_columns()
    q1 = list(cols["q1"])
    q1[3] = None  # data row 4
    cols["q1"] = pa.array(q1, type=pa.float64())
    path = _parquet(tmp_path / "null.parquet", cols)
    err = _raises(load_generic, path, urdf, GAINS)
    assert "row 4, field 'q1' = null: missing value" in str(err)
    assert [(d.row, d.field) for d in err.defects] == [(4, "q1")]


@pytest.mark.parametrize("kind", ["timestamp_ms", "timestamp_us_utc", "date", "duration", "bool_t", "bool_extra"])
def test_parquet_timestamp_and_bool_columns_refused(tmp_path, urdf, kind):
    import pyarrow as pa

    a = _good_rows()
    cols: dict = _good_parquet_columns(a)
    ms = np.round(a[:, 0] * 1000).astype(np.int64)
    col = {
        "timestamp_ms": ("t", pa.array(ms.astype("datetime64[ms]")), "timestamp[ms]"),
        "timestamp_us_utc": ("t", pa.array(ms * 1000, type=pa.timestamp("us", tz="UTC")), "timestamp[us, tz=UTC]"),
        "date": ("t", pa.array(np.arange(40).astype("datetime64[D]")), "date32"),
        "duration": ("t", pa.array(ms, type=pa.duration("ms")), "duration[ms]"),
        "bool_t": ("t", pa.array(np.arange(40) % 2 == 0), "bool"),
        "bool_extra": ("contact", pa.array(np.zeros(40, dtype=bool)), "bool"),
    }[kind]
    cols[col[0]] = col[1]
    path = _parquet(tmp_path / f"{kind}.parquet", cols)
    for repair in (False, True):
        msg = str(_raises(load_generic, path, urdf, GAINS, repair=repair))
        assert str(path) in msg and f"column {col[0]!r} has type {col[2]}" in msg
        assert "time must be float seconds" in msg


@pytest.mark.parametrize("kind", ["iso_time", "bool_text", "label"])
def test_csv_non_numeric_column_refused_as_a_whole(tmp_path, urdf, kind):
    a = _good_rows()
    rows = _fmt_rows(a)
    if kind == "iso_time":
        rows = [f"2024-05-01T10:00:{0.5 + 0.01 * k:06.3f}," + r.split(",", 1)[1] for k, r in enumerate(rows)]
        header, col, pos = HEADER, "t", 1
    else:
        vals = ["true", "false"] if kind == "bool_text" else ["up", "down"]
        rows = [f"{r},{vals[k % 2]}" for k, r in enumerate(rows)]
        header, col, pos = HEADER + [kind], kind, 20
    path = _write(tmp_path / f"{kind}.csv", rows, header=header)
    for repair in (False, True):
        err = _raises(load_generic, path, urdf, GAINS, repair=repair)
        msg = str(err)
        assert str(path) in msg and f"column {col!r} (column {pos}) holds no number in any of its 40 rows" in msg
        assert "row 2:" in msg and "time must be float seconds" in msg
        assert len(err.defects) == 40 and {d.field for d in err.defects} == {col}


def test_csv_text_in_time_column_says_float_seconds(tmp_path, urdf):
    path = _write(tmp_path / "t_text.csv", _set(_fmt_rows(_good_rows()), 4, 0, "10:00:00"))
    msg = str(_raises(load_generic, path, urdf, GAINS))
    assert "row 6, field 't' = '10:00:00': not a number: time must be float seconds" in msg


# --- UR10e: messages name the schema column, not the raw index -------------------------------------------------
@pytest.mark.parametrize("width,col,name", [(19, 14, "i2"), (19, 0, "t"), (19, 8, "qd2"), (31, 20, "i_des2"),
                                            (31, 30, "tau_des6")])
def test_ur10e_messages_name_schema_columns(tmp_path, width, col, name):
    a = _good_rows()
    if width == 31:
        a = np.column_stack([a, 0.4 * a[:, 13:19], 4.0 * a[:, 13:19]])
    names = COLUMNS_31 if width == 31 else COLUMNS_19
    assert names[col] == name
    path = _write(tmp_path / "ur.csv", _set(_fmt_rows(a), 10, col, "abc"), header=None)
    err = _raises(load_ur10e_csv, path)
    msg = str(err)
    assert str(path) in msg and f"row 11, field {name!r} = 'abc': not a number" in msg
    assert re.search(r"'c\d+'", msg) is None and all(d.field == name for d in err.defects)
    nan = _write(tmp_path / "ur_nan.csv", _set(_fmt_rows(a), 12, col, "nan"), header=None)
    err = _raises(load_ur10e_csv, nan)
    assert f"row 13, field {name!r}" in str(err) and re.search(r"'c\d+'", str(err)) is None


def test_real_ur10e_messages_name_schema_columns(ur10e_dir):
    known = set(COLUMNS_31) | {"<row>", "q"}
    for f in ("ur-19_09_27-11_32_02.csv", "ur-20_02_19_15harm50secLoad.csv"):
        err = _raises(load_ur10e_csv, ur10e_dir / "identification_data" / f)
        assert {d.field for d in err.defects} <= known
        assert re.search(r"field 'c\d+'", str(err)) is None


# --- repair: a bad first line is one dropped row ---------------------------------------------------------------
FIRST_LINE = {
    "truncated": lambda r: ",".join(r.split(",")[:10]),
    "too_many": lambda r: r + ",1,2,3,4,5,6",
    "text": lambda r: r.replace(r.split(",")[3], "x?", 1),
    "absurd": lambda r: "0.49," + ",".join(["253.0"] * 18),
    "garbage": lambda r: "\x00\x01 binary junk",
}


@pytest.mark.parametrize("kind", list(FIRST_LINE))
def test_ur10e_bad_first_line_dropped_in_repair(tmp_path, kind):
    rows = _fmt_rows(_good_rows())
    rows[0] = FIRST_LINE[kind](rows[0])
    path = _write(tmp_path / f"first_{kind}.csv", rows, header=None)
    err = _raises(load_ur10e_csv, path)
    assert str(path) in str(err) and "row 1," in str(err) and {d.row for d in err.defects} == {1}
    clip, rep = load_ur10e_csv_report(path, repair=True)
    assert rep.dropped_rows == [1] and len(clip) == 39
    assert clip.meta.extra["t0"] == pytest.approx(0.51) and clip.meta.extra["n_columns"] == 19
    assert "row 1" in str(rep)


def test_ur10e_header_line_in_headerless_file_reported(tmp_path):
    path = _write(tmp_path / "with_header.csv", _fmt_rows(_good_rows()), header=COLUMNS_19)
    err = _raises(load_ur10e_csv, path)
    assert "row 1, field '<row>'" in str(err) and "this format has no header" in str(err)
    clip, rep = load_ur10e_csv_report(path, repair=True)
    assert rep.dropped_rows == [1] and len(clip) == 40


def test_ur10e_no_line_of_accepted_width_still_refused(tmp_path):
    path = _write(tmp_path / "w.csv", [",".join(["0"] * 25)] * 3, header=None)
    msg = str(_raises(load_ur10e_csv, path, repair=True))
    assert str(path) in msg and "row 1 has 25 fields; expected one of [19, 31]" in msg


def test_generic_bad_first_data_row_dropped_but_header_required(tmp_path, urdf):
    rows = _set(_fmt_rows(_good_rows()), 0, 2, "oops")
    path = _write(tmp_path / "first.csv", rows)
    err = _raises(load_generic, path, urdf, GAINS)
    assert "row 2, field 'q2'" in str(err)
    clip, rep = load_table(path, from_urdf(urdf, drive_gain=GAINS), repair=True)
    assert rep.dropped_rows == [2] and len(clip) == 39
    no_header = _write(tmp_path / "no_header.csv", _fmt_rows(_good_rows()), header=None)
    msg = str(_raises(load_generic, no_header, urdf, GAINS, repair=True))
    assert str(no_header) in msg and "line 1 is not a header" in msg


def test_too_few_rows_after_repair_says_why(tmp_path, urdf):
    rows = _fmt_rows(_good_rows(3))
    rows = _set(_set(rows, 0, 1, "nan"), 1, 1, "nan")
    path = _write(tmp_path / "few.csv", rows)
    msg = str(_raises(load_generic, path, urdf, GAINS, repair=True))
    assert "fewer than 2 usable rows (3 data row(s), 2 dropped as bad)" in msg and "row 2, field 'q1'" in msg


# --- drive gains -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [0.0, -8.0, np.nan, np.inf])
def test_bad_drive_gain_refused(tmp_path, urdf, bad):
    path = _write(tmp_path / "ok.csv", _fmt_rows(_good_rows()))
    gains = list(GAINS)
    gains[2] = bad
    for load in (lambda: load_generic(path, urdf, gains),
                 lambda: load_table(path, from_urdf(urdf, drive_gain=gains))):
        msg = str(_raises(load))
        assert str(path) in msg and f"joint 3 = {bad:.6g}" in msg and "finite number > 0" in msg
    ur = _write(tmp_path / "ur.csv", _fmt_rows(_good_rows()), header=None)
    g = UR10E_DRIVE_GAINS.copy()
    g[2] = bad
    msg = str(_raises(load_ur10e_csv, ur, repair=True, gains=g))
    assert str(ur) in msg and f"joint 3 = {bad:.6g}" in msg and "finite number > 0" in msg


def test_wrong_number_of_ur10e_gains_refused(tmp_path):
    ur = _write(tmp_path / "ur.csv", _fmt_rows(_good_rows()), header=None)
    for g in (UR10E_DRIVE_GAINS[:5], 10.0):
        msg = str(_raises(load_ur10e_csv, ur, gains=g))
        assert str(ur) in msg and "expected 6" in msg


# --- exact messages: the missing columns, time stamps in ms, the repair hint, the locked joints --------------------
def test_missing_columns_are_named_exactly(tmp_path, urdf):
    a = _good_rows()
    keep = [k for k, h in enumerate(HEADER) if h not in ("qd3", "qd5")]
    path = _write(tmp_path / "noqd.csv", _fmt_rows(a[:, keep]), header=[HEADER[k] for k in keep])
    msg = str(_raises(load_generic, path, urdf, GAINS))
    assert str(path) in msg and "missing column(s) ['qd3', 'qd5']" in msg


@pytest.mark.parametrize("scale,unit,step", [(1e3, "milliseconds", "10 ms"), (1e6, "microseconds", "10 ms")])
def test_time_stamps_in_ms_are_named_with_the_real_step(tmp_path, urdf, scale, unit, step):
    a = _good_rows()
    a[:, 0] *= scale
    path = _write(tmp_path / "ms.csv", _fmt_rows(a))
    for repair in (False, True):  # no repair fixes a unit
        msg = str(_raises(load_generic, path, urdf, GAINS, repair=repair))
        assert msg.startswith(f"{path}: column 't'") and f"looks like {unit} (a step of {step}, 100 Hz)" in msg
        assert "jumps" not in msg and "\n" not in msg


def test_repair_is_offered_only_where_it_keeps_rows(tmp_path, urdf):
    a = _good_rows()
    rows = _set(_fmt_rows(a), 4, 8, "nan")
    path = _write(tmp_path / "one.csv", rows)
    msg = str(_raises(load_generic, path, urdf, GAINS))
    first = msg.splitlines()[0]
    assert f"{path}: 1 bad value(s) in 1 row(s), first row 6, field 'qd2' = nan" in first
    assert "--repair" in first and "drop these 1 of 40 rows" in first
    a[:, 7:13] = 50.0  # every velocity far past the CURA6 limits: repair would drop every row
    path = _write(tmp_path / "all.csv", _fmt_rows(a))
    first = str(_raises(load_generic, path, urdf, GAINS)).splitlines()[0]
    assert "--repair" not in first and "repair cannot help: it would drop 40 of 40 rows" in first


def test_joint_count_errors_name_the_locked_joints(tmp_path):
    """A file of a 3-joint arm whose URDF also has a prismatic joint: the error says that joint was locked."""
    from tests.test_urdf_io import arm_urdf

    path = tmp_path / "arm.urdf"
    path.write_text(arm_urdf())
    robot = from_urdf(path, base_link="base")
    T = 20
    t = np.arange(T) * 0.01
    cols = ["t"] + [f"{p}{j}" for p in ("q", "qd", "tau") for j in (1, 2, 3, 4)]
    data = np.column_stack([t, np.zeros((T, 12))])
    csv = tmp_path / "four.csv"
    np.savetxt(csv, data, delimiter=",", header=",".join(cols), comments="")
    msg = str(_raises(load_table, csv, robot))
    assert "['q4', 'qd4', 'tau4'] name joint(s) beyond the 3 joints" in msg
    assert "locked: torso_joint (outside the base_link..tip_link chain) at 0, finger_joint (prismatic) at 0.01" in msg
