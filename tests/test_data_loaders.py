"""Loaders and bad input: generic CSV/Parquet + URDF schema, UR10e files (real defects), the clip store."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.data.generic import load_generic, load_table
from benchmark.data.schema import BadInputError
from benchmark.data.ur10e import (
    COLUMNS_31,
    UR10E_CONTROLLER_GAINS,
    UR10E_DRIVE_GAINS,
    load_ur10e_csv,
    load_ur10e_csv_report,
)
from identification.cura6 import cura6

N = 6
HEADER = ["t"] + [f"{p}{j}" for p in ("q", "qd", "i") for j in range(1, N + 1)]


def _good_rows(T: int = 40) -> np.ndarray:
    t = 0.5 + np.arange(T) * 0.01
    q = 0.1 * np.sin(np.outer(t, np.arange(1, N + 1)))
    qd = 0.1 * np.cos(np.outer(t, np.arange(1, N + 1))) * np.arange(1, N + 1)
    cur = 0.5 * np.sin(np.outer(t, np.ones(N)))
    return np.column_stack([t, q, qd, cur])


def _write(path: Path, rows: list[str], header: list[str] | None = HEADER) -> Path:
    lines = ([",".join(header)] if header else []) + rows
    path.write_text("\n".join(lines) + "\n")
    return path


def _fmt_rows(a: np.ndarray) -> list[str]:
    return [",".join(f"{x:.6f}" for x in r) for r in a]


@pytest.fixture(scope="module")
def urdf(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("urdf") / "cura6.urdf"
    cura6().to_urdf(p)
    return p


GAINS = list(cura6().drive_gain)


def test_generic_good_csv_and_parquet(tmp_path, urdf):
    a = _good_rows()
    clip = load_generic(_write(tmp_path / "ok.csv", _fmt_rows(a)), urdf, GAINS, payload_kg=1.5)
    assert len(clip) == 40 and clip.meta.payload_kg == 1.5
    np.testing.assert_allclose(clip.tau, np.round(a[:, 13:19], 6) * np.asarray(GAINS))
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({h: a[:, k] for k, h in enumerate(HEADER)}), tmp_path / "ok.parquet")
    clip2 = load_generic(tmp_path / "ok.parquet", urdf, GAINS)
    np.testing.assert_allclose(clip2.q, a[:, 1:7])


# (name, mutate rows (list of str) -> rows, expected row number (1-based line incl. header), field, reason part)
def _case_truncated(r):
    r[5] = ",".join(r[5].split(",")[:11])
    return r


def _case_extra(r):
    r[6] = r[6] + ",1.0"
    return r


def _set(r, k, col, val):
    parts = r[k].split(",")
    parts[col] = val
    r[k] = ",".join(parts)
    return r


CASES = [
    ("truncated", _case_truncated, 7, "<row>", "truncated"),
    ("too_many", _case_extra, 8, "<row>", "too many fields"),
    ("text", lambda r: _set(r, 3, 2, "abc"), 5, "q2", "not a number"),
    ("nan", lambda r: _set(r, 9, 8, "nan"), 11, "qd2", "not a finite"),
    ("inf", lambda r: _set(r, 9, 14, "inf"), 11, "i2", "not a finite"),
    ("backwards", lambda r: _set(r, 12, 0, "0.505"), 14, "t", "backwards"),
    ("duplicate", lambda r: _set(r, 12, 0, r[11].split(",")[0]), 14, "t", "duplicated"),
    ("q_limit", lambda r: _set(r, 20, 3, "7.0"), 22, "q3", "position limit"),
    ("qd_limit", lambda r: _set(r, 21, 9, "40.0"), 23, "qd3", "velocity limit"),
    ("current_limit", lambda r: _set(r, 22, 13, "99.0"), 24, "i1", "current limit"),
]


@pytest.mark.parametrize("name,mutate,row,field,reason", CASES, ids=[c[0] for c in CASES])
def test_generic_bad_input_named_and_repaired(tmp_path, urdf, name, mutate, row, field, reason):
    rows = mutate(_fmt_rows(_good_rows()))
    path = _write(tmp_path / f"{name}.csv", rows)
    with pytest.raises(BadInputError) as exc:
        load_generic(path, urdf, GAINS)
    msg = str(exc.value)
    assert str(path) in msg and f"row {row}," in msg and f"'{field}'" in msg and reason in msg
    assert any(d.row == row and d.field == field for d in exc.value.defects)
    clip, rep = load_table(path, _robot(urdf), repair=True)
    assert row in rep.dropped_rows and len(rep.dropped_rows) <= 2
    assert len(clip) == 40 - len(rep.dropped_rows)
    assert clip.meta.extra["dropped_rows"] == rep.dropped_rows and str(path) in str(rep)


def _robot(urdf):
    from identification.urdf import from_urdf

    return from_urdf(urdf, drive_gain=GAINS)


def test_generic_missing_columns_and_missing_file(tmp_path, urdf):
    path = _write(tmp_path / "cols.csv", [",".join(["0"] * 13)], header=HEADER[:13])
    with pytest.raises(BadInputError, match=r"missing column.*i1\.\.i6 or tau1\.\.tau6"):
        load_generic(path, urdf, GAINS)
    with pytest.raises(FileNotFoundError):
        load_generic(tmp_path / "nope.csv", urdf, GAINS)


def test_ur10e_format_wrong_width_and_position_jump(tmp_path):
    a = _good_rows()
    path = _write(tmp_path / "w.csv", [",".join(["0"] * 25)] * 3, header=None)
    with pytest.raises(BadInputError, match=r"row 1 has 25 fields; expected one of \[19, 31\]"):
        load_ur10e_csv(path)
    rows = _fmt_rows(a)
    rows = _set(rows, 15, 2, "2.5")  # q2 jumps 2.5 rad in 10 ms, inside the position limit
    path = _write(tmp_path / "jump.csv", rows, header=None)
    with pytest.raises(BadInputError, match=r"row 16, field 'q2'.*position jumps"):
        load_ur10e_csv(path)
    clip, rep = load_ur10e_csv_report(path, repair=True)
    assert rep.dropped_rows == [16] and len(clip) == 39
    assert clip.t[0] == 0.0 and clip.meta.extra["t0"] == pytest.approx(0.5)
    np.testing.assert_allclose(clip.tau, clip.current * UR10E_DRIVE_GAINS)
    alt = load_ur10e_csv(path, repair=True, gains=UR10E_CONTROLLER_GAINS)
    np.testing.assert_allclose(alt.tau, alt.current * UR10E_CONTROLLER_GAINS)


def test_ur10e_31_columns(tmp_path):
    a = _good_rows()
    full = np.column_stack([a, 0.4 * a[:, 13:19], 4.0 * a[:, 13:19]])
    path = _write(tmp_path / "ur-20_01_13-load_2600.csv", _fmt_rows(full), header=None)
    clip = load_ur10e_csv(path)
    assert len(COLUMNS_31) == 31 and clip.meta.payload_kg == 2.6
    np.testing.assert_allclose(clip.extra["tau_des"], np.round(full[:, 25:31], 6))
    np.testing.assert_allclose(clip.extra["i_des"], np.round(full[:, 19:25], 6))


# --- the real UR10e files (outside the repository) -----------------------------------------------------------
def test_real_ur10e_defects_detected_and_repaired(ur10e_dir):
    f1 = ur10e_dir / "identification_data" / "ur-19_09_27-11_32_02.csv"
    f2 = ur10e_dir / "identification_data" / "ur-20_02_19_15harm50secLoad.csv"
    n_lines = {f: sum(1 for line in f.read_text().splitlines() if line.strip()) for f in (f1, f2)}
    for f in (f1, f2):
        with pytest.raises(BadInputError) as exc:
            load_ur10e_csv(f)
        assert str(f) in str(exc.value) and "row " in str(exc.value) and "field" in str(exc.value)
        clip, rep = load_ur10e_csv_report(f, repair=True)
        assert 3 <= len(rep.dropped_rows) <= 25
        assert all(r <= 25 for r in rep.dropped_rows[:-1])  # corrupted rows sit near the start
        assert len(clip) == n_lines[f] - len(rep.dropped_rows)
        assert np.all(np.diff(clip.t) > 0) and np.all(np.abs(clip.q) <= 2 * np.pi + 1e-3)
    # the truncated last line of the second file is one of the dropped rows, reported as truncated
    _, rep2 = load_ur10e_csv_report(f2, repair=True)
    last = n_lines[f2]
    assert rep2.dropped_rows[-1] == last
    assert any(d.row == last and "truncated" in d.reason for d in rep2.defects)
    # a clean file loads strictly, with the vendor torque of the 31-column format
    clean = load_ur10e_csv(ur10e_dir / "validation_data" / "ur-20_01_17-ptp_10_points.csv")
    assert clean.meta.extra["n_columns"] == 31 and clean.extra["tau_des"].shape == clean.q.shape
    assert clean.meta.role == "test" and np.median(np.diff(clean.t)) == pytest.approx(0.01, abs=0.002)


def test_generic_parquet_bad_values_named(tmp_path, urdf):
    import pyarrow as pa
    import pyarrow.parquet as pq

    a = _good_rows()
    a[7, 4] = np.nan  # q4 at data row 8
    a[20, 0] = a[19, 0]  # duplicated time at data row 21
    path = tmp_path / "bad.parquet"
    pq.write_table(pa.table({h: a[:, k] for k, h in enumerate(HEADER)}), path)
    with pytest.raises(BadInputError) as exc:
        load_generic(path, urdf, GAINS)
    rows = {(d.row, d.field) for d in exc.value.defects}
    assert (8, "q4") in rows and (21, "t") in rows
    clip, rep = load_table(path, _robot(urdf), repair=True)
    assert rep.dropped_rows == [8, 21] and len(clip) == 38
