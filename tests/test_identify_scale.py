"""Identification at scale: the normal-equation path against the dense regressor, the QR reference path, and the
fast CSV reader and validation against the row-by-row ones (same numbers, rows and defects)."""

from __future__ import annotations

import numpy as np
import pytest

import benchmark.data.generic as generic
from benchmark.data.schema import check_continuity, check_time
from identification.base import random_states
from identification.cura6 import cura6
from identification.friction import friction_model
from identification.identify import Layout, SampleCache, identify, structural_base
from identification.normal_equations import accumulate_normal, least_squares_factor

TIGHT = dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10, max_iter=300)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


@pytest.fixture(scope="module")
def problem():
    """CURA6 with a payload, 400 random states, torque of a perturbed truth + viscous/Coulomb friction + noise."""
    from identification.identify import perturbed_robot, simulate_run

    robot = cura6(payload=1.0)
    q, qd, qdd = random_states(robot, 400, seed=3)
    tau = simulate_run(perturbed_robot(robot, seed=1), q, qd, qdd, seed=2)
    return robot, q, qd, qdd, tau


@pytest.mark.parametrize("friction, rotor", [("viscous_coulomb", False), ("cubic", True)])
def test_normal_equations_equal_the_dense_products(problem, friction, rotor):
    robot, q, qd, qdd, tau = problem
    layout = Layout(robot.n, friction_model(friction)[0], rotor, 0.01)
    acc = accumulate_normal(robot, layout, q, qd, qdd, tau, chunk=64)  # 7 chunks, the last one short
    w = layout.regressor(robot, q, qd, qdd)
    for j in range(robot.n):
        a = np.column_stack([w[:, j, :], tau[:, j]])
        assert rel(acc.gram[j], a.T @ a) < 1e-12
    assert acc.rows == q.shape[0]


def test_ols_and_wls_equal_dense_least_squares(problem):
    robot, q, qd, qdd, tau = problem
    layout = Layout(robot.n, friction_model("viscous_coulomb")[0], False, 0.01)
    base = structural_base(robot, layout)
    w = layout.regressor(robot, q, qd, qdd)[:, :, base.base_idx]  # (N, n, r), the dense base regressor
    sigma = np.array([0.5, 0.5, 0.4, 0.1, 0.1, 0.1])
    for method, weights in (("ols", None), ("wls", sigma)):
        model = identify(robot, q, qd, qdd, tau, method=method, weights=weights, chunk=64)
        scale = np.ones(robot.n) if weights is None else 1.0 / sigma
        a = (w * scale[None, :, None]).transpose(1, 0, 2).reshape(-1, base.rank)
        b = (tau * scale).T.ravel()
        x, *_ = np.linalg.lstsq(a, b, rcond=None)
        assert rel(model.theta_base, x) < 1e-9
        res = tau - np.einsum("sjr,r->sj", w, x)
        assert rel(model.residual_rms, np.sqrt(np.mean(res**2, axis=0))) < 1e-9
        cov = np.linalg.inv(a.T @ a)
        if method == "ols":
            cov = cov * np.sum(res**2) / (res.size - base.rank)
        assert rel(model.theta_base_se, np.sqrt(np.diag(cov))) < 1e-9
        assert model.info["cond_base_regressor"] == pytest.approx(
            np.linalg.cond(w.transpose(1, 0, 2).reshape(-1, base.rank)), rel=1e-9)


def test_lmi_factor_is_the_dense_objective(problem):
    """``||R x - c||^2`` differs from ``sum_j w_j^2 ||W_j x - tau_j||^2`` by a constant for every ``x``."""
    robot, q, qd, qdd, tau = problem
    layout = Layout(robot.n, friction_model("viscous_coulomb")[0], False, 0.01)
    acc = accumulate_normal(robot, layout, q, qd, qdd, tau, chunk=100)
    wts = np.linspace(0.5, 2.0, robot.n)
    r, c = least_squares_factor(*acc.normal(wts))
    w = layout.regressor(robot, q, qd, qdd)
    rng = np.random.default_rng(0)
    x0 = np.concatenate([robot.params(), np.zeros(layout.n_friction)])
    diffs, scale = [], []
    for _ in range(5):
        x = x0 * (1 + 0.3 * rng.standard_normal(layout.p))
        dense = float(np.sum((wts * (tau - w @ x)) ** 2))
        diffs.append(float(np.sum((r @ x - c) ** 2)) - dense)
        scale.append(dense)
    assert np.ptp(diffs) < 1e-9 * max(scale)


@pytest.mark.parametrize("friction, tol", [("viscous_coulomb", 1e-9), ("stribeck", 1e-6)])
@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_lmi_normal_path_equals_the_qr_reference(problem, friction, tol):
    """Solved to tight tolerances, the LMI on the normal equations and on the QR compression agree to 1e-9.

    With Stribeck friction the curve's fit (``scipy.optimize.least_squares``, stopping at ``ftol = 1e-8``) between
    the LMI solves turns any rounding-level change of its input into ~1e-7 of the result: 1e-6 there.
    """
    robot, q, qd, qdd, tau = problem
    q_t, qd_t, qdd_t = random_states(robot, 200, seed=9)
    pred = {}
    for acc in ("normal", "qr"):
        model = identify(robot, q, qd, qdd, tau, method="lmi", friction=friction, accumulation=acc,
                         solver_options=TIGHT)
        pred[acc] = model.predict(q_t, qd_t, qdd_t)
    assert rel(pred["normal"], pred["qr"]) < tol


def test_stribeck_normal_path_equals_the_qr_reference(problem):
    """The rigid body to 1e-9; the curve's fit amplifies rounding (see above): its predictions to 1e-6."""
    robot, q, qd, qdd, tau = problem
    models = {acc: identify(robot, q, qd, qdd, tau, method="ols", friction="stribeck", accumulation=acc)
              for acc in ("normal", "qr")}
    assert rel(models["normal"].theta_base, models["qr"].theta_base) < 1e-9
    q_t, qd_t, qdd_t = random_states(robot, 200, seed=9)
    assert rel(models["normal"].predict(q_t, qd_t, qdd_t), models["qr"].predict(q_t, qd_t, qdd_t)) < 1e-6


def test_sample_cache_shares_the_normal_equations(problem, monkeypatch):
    import identification.least_squares as ls

    robot, q, qd, qdd, tau = problem
    calls = []
    real = ls.accumulate_normal
    monkeypatch.setattr(ls, "accumulate_normal", lambda *a, **k: calls.append(a[1]) or real(*a, **k))
    cache = SampleCache()
    for method in ("ols", "wls", "lmi"):
        identify(robot, q, qd, qdd, tau, method=method, cache=cache)
    identify(robot, q, qd, qdd, tau, method="ols", friction="cubic", cache=cache)
    identify(robot, q, qd, qdd, tau.copy(), method="ols", cache=cache)  # other torque array: accumulated anew
    assert [lay.friction.name for lay in calls] == ["viscous_coulomb", "cubic", "viscous_coulomb"]


def test_unknown_accumulation_is_refused(problem):
    robot, q, qd, qdd, tau = problem
    with pytest.raises(ValueError, match="accumulation"):
        identify(robot, q, qd, qdd, tau, method="ols", accumulation="dense")


# --- fast CSV reading and validation ----------------------------------------------------------------------------
def _slow(monkeypatch, path):
    with monkeypatch.context() as m:
        m.setattr(generic, "_read_csv_fast", lambda p: None)
        return generic.read_csv_rows(path)


def _same(a, b) -> None:
    assert a[0] == b[0]
    assert a[1].shape == b[1].shape and np.array_equal(a[1], b[1], equal_nan=True)
    assert np.array_equal(a[2], b[2])
    assert [str(d) for d in a[3]] == [str(d) for d in b[3]]


def test_fast_csv_reader_reads_like_the_row_parser(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((300, 4)) * 10.0 ** rng.integers(-8, 8, (300, 4))
    lines = ["\ufeff t , a,b,c"] + [",".join(f"{v:.17g}" for v in row) for row in x]
    lines[5] = "1e5,.5,-0,inf"
    lines[6] = " 2 ,+3,4.,-1E-3"
    path = tmp_path / "clip.csv"
    path.write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")
    calls = []
    real = generic._read_csv_fast
    monkeypatch.setattr(generic, "_read_csv_fast", lambda p: calls.append(p) or real(p))
    fast = real(path)
    assert fast is not None  # the fast path took it
    _same(fast, _slow(monkeypatch, path))
    _same(generic.read_csv_rows(path), fast)
    assert calls


@pytest.mark.parametrize("body", [
    "t,a\n1,2\n\n3,4\n",  # a blank line: row numbers shift
    "t,a\n1,2\n3,1_000\n",  # float() takes it, pyarrow does not
    "t,a\n1,2\n3,nan(1)\n",  # pyarrow takes it, float() does not
    "t,a\n1,2\n3\n4,5\n",  # a truncated row
    't,a\n1,"2"\n3,4\n',  # a quoted field
    "t,a\n1,2\n3,x\n",  # text
    "t,t\n1,2\n",  # duplicated name
    "1,2\n3,4\n",  # no header
    "\nt,a\n1,2\n",  # blank first line
])
def test_fast_csv_reader_declines_what_only_the_row_parser_reads_alike(tmp_path, monkeypatch, body):
    path = tmp_path / "clip.csv"
    path.write_text(body)
    assert generic._read_csv_fast(path) is None
    try:
        expect = _slow(monkeypatch, path)
    except generic.BadInputError as exc:
        with pytest.raises(generic.BadInputError, match="clip.csv") as got:
            generic.read_csv_rows(path)
        assert str(got.value) == str(exc)
        return
    _same(generic.read_csv_rows(path), expect)


def _loop_only(fn, monkeypatch, *args, **kw):
    """``fn`` with its vectorised shortcut disabled (the reference loop)."""
    import benchmark.data.schema as schema

    with monkeypatch.context() as m:
        m.setattr(schema, "_all_consistent", lambda *a, **k: False)
        return fn(*args, **kw)


def test_vectorised_time_and_continuity_checks_agree_with_the_loop(monkeypatch):
    import benchmark.data.schema as schema

    rng = np.random.default_rng(1)
    t = np.arange(2000) * 0.01
    q = np.cumsum(rng.normal(0, 0.002, (2000, 3)), axis=0)
    qd_max = np.full(3, 2.0)
    rows = np.arange(2, 2002)
    names = ["q1", "q2", "q3"]
    assert schema._all_consistent(t, q, qd_max, 2.0, 0.02, 10)
    assert check_continuity(t, q, rows, "f", names, qd_max) == []
    bad_q = q.copy()
    bad_q[700, 1] += 1.0  # a jump no velocity explains
    assert not schema._all_consistent(t, bad_q, qd_max, 2.0, 0.02, 10)
    got = check_continuity(t, bad_q, rows, "f", names, qd_max)
    assert [d.row for d in got] == [702] and got == _loop_only(check_continuity, monkeypatch, t, bad_q, rows, "f",
                                                               names, qd_max)
    assert check_time(t, rows, "f", max_gap=1.0) == []
    bad_t = t.copy()
    bad_t[100] = bad_t[99]
    bad_t[500] += 5.0
    got = check_time(bad_t, rows, "f", max_gap=1.0)
    assert [d.row for d in got] == [102, 502]


def test_stribeck_fit_residual_equals_the_curve_bit_for_bit(monkeypatch):
    """``fit_stribeck``'s in-place residual is ``stribeck_torque(v, x) - r`` exactly (so the fit is unchanged)."""
    import scipy.optimize

    from identification import friction as fr

    rng = np.random.default_rng(4)
    qd = rng.uniform(-2.0, 2.0, (3000, 2))
    curve = np.array([[1.0, 1.5, 0.1, 0.5, 0.05], [0.5, 0.9, 0.2, 0.3, -0.1]])
    resid = fr.stribeck_torque(qd, curve) + 0.05 * rng.standard_normal(qd.shape)
    checked = []
    real = scipy.optimize.least_squares

    def spy(fun, x0, **kw):
        v, r = fun.__defaults__[:2]
        for x in (x0, x0 * 1.3 + 0.01, np.array([0.7, 2.0, 0.05, 0.1, -0.2])):
            want = fr.stribeck_torque(v[:, None], x[None, :])[:, 0] - r
            assert np.array_equal(fun(x), want)
        checked.append(True)
        return real(fun, x0, **kw)

    monkeypatch.setattr(fr.scipy.optimize, "least_squares", spy)
    out = fr.fit_stribeck(qd, resid)
    assert len(checked) == 2 and np.allclose(out, curve, rtol=0.2, atol=0.05)
