"""Dataset schema: a dataset is a list of :class:`Clip`; a clip is one continuous recording of one arm.

Signals are as the robot gives them (no filtering): time ``t`` [s], motor/joint position ``q`` [rad], feedback
velocity ``qd`` [rad/s], and either motor current ``current`` [A] or joint torque ``tau`` [Nm] (both may be present;
``tau = drive_gain * current`` is derived in :mod:`benchmark.data.preprocess`). Metadata says what the clip is.

Bad input is never used silently: every check below yields :class:`Defect` records (file, 1-based row, field,
value, reason). Loaders raise :class:`BadInputError` listing them, or -- with an explicit ``repair=True`` -- drop the
offending rows and report every dropped row (:class:`RepairReport`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: defects shown in full in an error message; the rest are counted (all are kept in ``BadInputError.defects``)
MAX_DEFECTS_IN_MESSAGE = 12


@dataclass(frozen=True)
class Defect:
    """One bad value: ``row`` is the 1-based line (CSV) or row (Parquet) number in ``file``."""

    file: str
    row: int
    field: str
    value: str
    reason: str

    def __str__(self) -> str:
        return f"{self.file}: row {self.row}, field {self.field!r} = {self.value}: {self.reason}"


class BadInputError(ValueError):
    """Input data that cannot be used as it is; the message names the file, the row and the field.

    ``defects`` holds every :class:`Defect` found (the message shows the first :data:`MAX_DEFECTS_IN_MESSAGE`).
    """

    def __init__(self, message: str, defects: Sequence[Defect] = ()):
        super().__init__(message)
        self.defects: list[Defect] = list(defects)


@dataclass
class RepairReport:
    """What ``repair=True`` dropped: every defect found and the sorted 1-based rows removed."""

    file: str
    defects: list[Defect]
    dropped_rows: list[int]

    def __str__(self) -> str:
        if not self.dropped_rows:
            return f"{self.file}: no defects"
        lines = [f"{self.file}: dropped {len(self.dropped_rows)} row(s): {self.dropped_rows}"]
        by_row: dict[int, list[Defect]] = {}
        for d in self.defects:
            by_row.setdefault(d.row, []).append(d)
        for row in self.dropped_rows:
            ds = by_row[row]
            more = f" (+{len(ds) - 1} more in this row)" if len(ds) > 1 else ""
            lines.append(f"  row {row}, field {ds[0].field!r} = {ds[0].value}: {ds[0].reason}{more}")
        return "\n".join(lines)


@dataclass
class ClipMeta:
    """Metadata of a clip."""

    robot: str  # e.g. "cura6", "ur10e"
    name: str  # unique within the dataset
    payload_kg: float | None = None  # known payload mass, None if unknown
    speed_pct: float | None = None  # speed as % of joint maximum velocity, None if unknown
    role: str = "train"  # "train" | "test"
    source: str = "simulated"  # "simulated" (the twin) | "measured" (a real robot) | free text for a file path
    extra: dict = field(default_factory=dict)


@dataclass
class Clip:
    """One recording. Arrays are (T,) for ``t`` and (T, n) for joint signals, float64."""

    t: np.ndarray  # s, strictly increasing
    q: np.ndarray  # rad
    qd: np.ndarray  # rad/s, feedback velocity
    meta: ClipMeta
    current: np.ndarray | None = None  # A, motor current
    tau: np.ndarray | None = None  # Nm, joint torque (measured, or drive_gain * current)
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # e.g. "tau_des" (vendor model), "tau_true" (twin)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])


# --- checks -----------------------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    s = f"{x:.6g}"
    return s if len(s) < 40 else s[:37] + "..."


def check_finite(data: np.ndarray, names: Sequence[str], rows: np.ndarray, file: str) -> list[Defect]:
    """NaN/inf entries of ``data`` (R, C) -> defects (``rows`` gives each row's 1-based number)."""
    bad = np.argwhere(~np.isfinite(data))
    return [Defect(file, int(rows[r]), names[c], _fmt(data[r, c]), "not a finite number") for r, c in bad]


def check_bounds(data: np.ndarray, names: Sequence[str], rows: np.ndarray, file: str, lo: np.ndarray,
                 hi: np.ndarray, what: str) -> list[Defect]:
    """Entries outside ``[lo, hi]`` (per column) -> defects; ``what`` names the limit (e.g. "position limit")."""
    lo = np.broadcast_to(np.asarray(lo, float), (data.shape[1],))
    hi = np.broadcast_to(np.asarray(hi, float), (data.shape[1],))
    with np.errstate(invalid="ignore"):
        bad = np.argwhere(np.isfinite(data) & ((data < lo) | (data > hi)))
    return [
        Defect(file, int(rows[r]), names[c], _fmt(data[r, c]), f"outside the {what} [{lo[c]:.4g}, {hi[c]:.4g}]")
        for r, c in bad
    ]


def check_time(t: np.ndarray, rows: np.ndarray, file: str, name: str = "t", max_gap: float | None = None
               ) -> list[Defect]:
    """Non-monotonic or duplicated time stamps (and, if ``max_gap`` [s], jumps forward by more than it).

    Each row is compared with the last row that passed, so one corrupted stamp flags one row, not all later ones.
    """
    out: list[Defect] = []
    d = np.diff(t)
    if np.all(np.isfinite(t)) and np.all(d > 0) and (max_gap is None or np.all(d <= max_gap)):
        return out  # the common case, vectorised: every stamp passes (the loop below would flag none)
    last = None
    for k in range(t.shape[0]):
        tk = t[k]
        if not np.isfinite(tk):
            continue
        if last is not None:
            if tk == last:
                out.append(Defect(file, int(rows[k]), name, _fmt(tk), f"duplicated time stamp (previous {last:.6g})"))
                continue
            if tk < last:
                out.append(Defect(file, int(rows[k]), name, _fmt(tk),
                                  f"time goes backwards (previous kept {last:.6g})"))
                continue
            if max_gap is not None and tk - last > max_gap:
                out.append(Defect(file, int(rows[k]), name, _fmt(tk),
                                  f"time jumps {tk - last:.4g} s forward (> {max_gap:.4g} s)"))
                continue
        last = tk
    return out


def check_time_unit(t: np.ndarray, file: str, max_step: float, name: str = "t") -> None:
    """:class:`BadInputError` when the median forward step of ``t`` exceeds ``max_step`` [s]: time stamps in ms or
    us, not s (else every row would be reported as a jump forward). The message names the column and the step the
    stamps would mean in ms (or us)."""
    t = np.asarray(t, float)
    d = np.diff(t[np.isfinite(t)])
    d = d[d > 0]
    if d.size < 2:
        return
    step = float(np.median(d))
    if step <= max_step:
        return
    unit, scale = ("milliseconds", 1e3) if step < 1e3 else ("microseconds", 1e6)
    real_ms = step / scale * 1e3
    raise BadInputError(f"{file}: column {name!r}: the median time step is {step:.6g}, longer than {max_step:g} s; "
                        f"{name} must be in seconds [s] -- it looks like {unit} (a step of {real_ms:.6g} ms, "
                        f"{scale / step:.6g} Hz): divide the column by {scale:g}")


def _all_consistent(t: np.ndarray, q: np.ndarray, qd_max: np.ndarray, factor: float, slack: float, look: int,
                    block: int = 65536) -> bool:
    """True when :func:`check_continuity` keeps every row: each row agrees with its successor and with at least
    half of its next ``look`` rows. The same comparisons as its loop (same arithmetic, so the same outcome), done on
    arrays in blocks of rows."""
    T = t.shape[0]
    lim = factor * qd_max
    for s in range(0, T, block):
        k = np.arange(s, min(s + block, T))
        n_ok = np.zeros(k.size, dtype=np.int64)
        n_next = np.minimum(T - 1 - k, look)
        for d in range(1, look + 1):
            has = k + d < T
            a, b = k[has], k[has] + d
            good = np.all(np.abs(q[b] - q[a]) <= lim * np.abs(t[b] - t[a])[:, None] + slack, axis=1)
            if d == 1 and not good.all():
                return False
            n_ok[has] += good
        if np.any(2 * n_ok < n_next):
            return False
    return True


def check_continuity(t: np.ndarray, q: np.ndarray, rows: np.ndarray, file: str, names: Sequence[str],
                     qd_max: np.ndarray, factor: float = 2.0, slack: float = 0.02, look: int = 10) -> list[Defect]:
    """Position jumps no velocity within limits explains: ``|q_k - q_prev| > factor qd_max dt + slack`` [rad].

    ``q_prev`` is the last row that passed; the first anchor is the first row consistent with its successor.
    """
    out: list[Defect] = []
    T = t.shape[0]
    if T < 2:
        return out
    qd_max = np.asarray(qd_max, float)

    def ok(a: int, b: int) -> np.ndarray:
        dt = abs(t[b] - t[a])
        return np.abs(q[b] - q[a]) <= factor * qd_max * dt + slack

    def agrees(k: int) -> bool:
        """Row k is consistent with at least half of the next ``look`` rows (or there are none)."""
        nxt = range(k + 1, min(T, k + 1 + look))
        if not nxt:
            return True
        return 2 * sum(bool(ok(k, m).all()) for m in nxt) >= len(nxt)

    if _all_consistent(t, q, qd_max, factor, slack, look):
        return out  # the common case, vectorised: every row is kept (the loop below would flag none)
    anchor = 0
    while anchor < T - 1 and not agrees(anchor):
        anchor += 1
    if anchor == T - 1:
        anchor = 0
    for k in range(anchor):
        out.append(Defect(file, int(rows[k]), "q", "-",
                          f"position inconsistent with the following {look} rows (velocity limits)"))
    last = anchor
    for k in range(anchor + 1, T):
        good = ok(last, k)
        if good.all() and agrees(k):
            last = k
            continue
        j = int(np.argmin(good)) if not good.all() else int(np.argmax(np.abs(q[k] - q[last])))
        out.append(Defect(file, int(rows[k]), names[j], _fmt(q[k, j]),
                          f"position jumps {q[k, j] - q[last, j]:+.4g} rad in {t[k] - t[last]:.4g} s from the last "
                          f"good row, or disagrees with the following rows (velocity limit {qd_max[j]:.4g} rad/s)"))
    return out


def check_drive_gains(gains: Sequence[float] | np.ndarray, n: int, file: str) -> np.ndarray:
    """The ``n`` drive gains [Nm/A] as float64, or :class:`BadInputError` naming ``file`` and each bad joint.

    A gain converts motor current [A] to joint torque [Nm]; it must be a finite number > 0 for every joint (a zero
    gain would silently turn every torque into 0 Nm, a negative one flip its sign).
    """
    try:
        g = np.asarray(gains, dtype=float)
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"{file}: drive gains {gains!r} are not numbers ({exc}); expected {n} finite gains "
                            "> 0 [Nm/A]") from exc
    if g.shape != (n,):
        raise BadInputError(f"{file}: {g.size} drive gain(s) of shape {g.shape} given, expected {n} (one per "
                            "joint, finite and > 0 [Nm/A])")
    bad = [f"joint {j + 1} = {_fmt(x)}" for j, x in enumerate(g) if not (np.isfinite(x) and x > 0)]
    if bad:
        raise BadInputError(f"{file}: drive gain(s) {', '.join(bad)} [Nm/A]: every gain must be a finite number > 0 "
                            "(torque = gain x current)")
    return g


def raise_or_repair(defects: Sequence[Defect], n_rows: int, row_numbers: np.ndarray, file: str, repair: bool,
                    ) -> tuple[np.ndarray, RepairReport]:
    """With defects and ``repair`` False: raise :class:`BadInputError`. Else return the keep-mask and the report."""
    defects = sorted(defects, key=lambda d: (d.row, d.field))
    if defects and not repair:
        shown = "\n  ".join(str(d) for d in defects[:MAX_DEFECTS_IN_MESSAGE])
        more = len(defects) - MAX_DEFECTS_IN_MESSAGE
        rows = sorted({d.row for d in defects})
        first = defects[0]
        kept = n_rows - len(rows)
        if kept >= 2:
            hint = (f"pass repair=True / --repair (a dataset manifest: \"repair\": true) to drop these {len(rows)} of "
                    f"{n_rows} rows; every dropped row is reported")
        else:
            hint = (f"repair cannot help: it would drop {len(rows)} of {n_rows} rows, leaving {kept}; check the "
                    "column units, the robot's limits (URDF <limit>) and that the file is of this robot")
        msg = (f"{file}: {len(defects)} bad value(s) in {len(rows)} row(s), first row {first.row}, field "
               f"{first.field!r} = {first.value}: {first.reason} ({hint})\n  {shown}"
               + (f"\n  ... and {more} more" if more > 0 else ""))
        raise BadInputError(msg, defects)
    dropped = sorted({d.row for d in defects})
    keep = ~np.isin(row_numbers, np.asarray(dropped, dtype=row_numbers.dtype))
    return keep, RepairReport(file, list(defects), dropped)
