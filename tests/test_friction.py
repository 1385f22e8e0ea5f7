"""Friction models: columns, registry, and recovery of known coefficients (jointly and on the residual)."""

from __future__ import annotations

import numpy as np
import pytest

from identification.cura6 import cura6
from identification.friction import (
    FRICTION_MODELS,
    STRIBECK_PARAMS,
    fit_stribeck,
    get_friction_model,
    smooth_sign,
    stribeck_torque,
)
from identification.identify import identify

NOISE = np.array([0.3, 0.3, 0.2, 0.05, 0.05, 0.05])  # Nm


def trajectory(robot, n_samples: int = 2000, seed: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random 5-harmonic Fourier series (period 10 s, two cycles) with analytic derivatives, within limits."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, n_samples, endpoint=False)
    wk = 2 * np.pi / 10.0 * np.arange(1, 6)
    s, c = np.sin(np.outer(t, wk)), np.cos(np.outer(t, wk))
    q, qd, qdd = (np.zeros((n_samples, robot.n)) for _ in range(3))
    for j in range(robot.n):
        a, b = rng.standard_normal(5), rng.standard_normal(5)
        qj, qdj, qddj = s @ (a / wk) - c @ (b / wk), c @ a + s @ b, -s @ (a * wk) + c @ (b * wk)
        k = min(0.6 * robot.qd_max[j] / np.abs(qdj).max(), 0.6 * robot.qdd_max[j] / np.abs(qddj).max(),
                1.2 / np.abs(qj).max())
        q[:, j], qd[:, j], qdd[:, j] = k * qj, k * qdj, k * qddj
    return q, qd, qdd


def test_registry_and_unknown_name():
    assert set(FRICTION_MODELS) == {"none", "viscous", "viscous_coulomb", "stribeck", "cubic"}
    assert get_friction_model("viscous_coulomb_offset") is get_friction_model("viscous_coulomb")
    with pytest.raises(ValueError, match="expected one of"):
        get_friction_model("dahl")


def test_columns_reproduce_the_documented_formulas(rng):
    qd = rng.uniform(-2, 2, (50, 3))
    vc = get_friction_model("viscous_coulomb")
    coeffs = rng.uniform(0.1, 2, (3, 3))
    cols = vc.columns(qd, 0.01)
    assert cols.shape == (50, 3, 9)
    expect = coeffs[:, 0] * qd + coeffs[:, 1] * np.tanh(qd / 0.01) + coeffs[:, 2]
    assert np.allclose(cols @ coeffs.ravel(), expect)
    assert np.allclose(vc.torque(qd, coeffs, 0.01), expect)
    cubic = get_friction_model("cubic")
    cc = rng.normal(size=(3, 5))
    expect = (cc[:, 0] * np.tanh(qd / 0.01) + cc[:, 1] * qd + cc[:, 2] * qd * np.abs(qd) + cc[:, 3] * qd**3
              + cc[:, 4])
    assert np.allclose(cubic.columns(qd, 0.01) @ cc.ravel(), expect)
    assert list(cubic.nonnegative(1)) == [True, True, False, False, False]
    assert np.array_equal(smooth_sign(np.array([-1.0, 0.0, 2.0]), 0.0), [-1.0, 0.0, 1.0])


def test_cubic_friction_recovered_jointly_with_rigid_body():
    robot = cura6()
    q, qd, qdd = trajectory(robot)
    c = np.column_stack([[3, 3, 2, 1, 1, 0.5], [2, 2, 1.5, 0.5, 0.5, 0.3], [-0.4, -0.5, -0.3, -0.1, -0.1, -0.05],
                         [0.1, 0.12, 0.08, 0.02, 0.02, 0.01], [0.2, -0.3, 0.1, 0.05, -0.05, 0.02]])
    fm = get_friction_model("cubic")
    rng = np.random.default_rng(3)
    tau = robot.rnea(q, qd, qdd) + fm.torque(qd, c) + NOISE * rng.standard_normal(q.shape)
    for method in ("ols", "lmi"):
        model = identify(robot, q, qd, qdd, tau, method=method, friction="cubic")
        got = model.friction_coeffs
        assert np.all(np.isfinite(got))
        assert np.allclose(got[:, :2], c[:, :2], rtol=0.1, atol=0.05), got
        assert np.allclose(model.friction_torque(qd), fm.torque(qd, c), atol=3 * NOISE.max())
        assert np.allclose(model.residual_rms, NOISE, rtol=0.1)
    assert np.all(model.friction_coeffs[:, :2] >= 0)


def test_stribeck_fit_on_a_pure_friction_curve():
    rng = np.random.default_rng(4)
    qd = rng.uniform(-1.5, 1.5, (3000, 2))
    true = np.array([[2.0, 3.5, 0.15, 1.2, 0.1], [1.0, 1.6, 0.08, 0.4, -0.05]])
    tau = stribeck_torque(qd, true) + 0.02 * rng.standard_normal(qd.shape)
    got = fit_stribeck(qd, tau)
    assert got.shape == (2, len(STRIBECK_PARAMS))
    assert np.allclose(got, true, rtol=0.05, atol=0.01), got


def test_stribeck_jointly_with_rigid_body_on_the_residual():
    robot = cura6()
    q, qd, qdd = trajectory(robot, seed=9)
    true = np.column_stack([[3, 3, 2, 1, 1, 0.5], [4.5, 4.5, 3, 1.5, 1.5, 0.8], [0.1] * 6,
                            [2, 2, 1.5, 0.5, 0.5, 0.3], [0.2, -0.3, 0.1, 0.05, -0.05, 0.02]])
    rng = np.random.default_rng(5)
    tau = robot.rnea(q, qd, qdd) + stribeck_torque(qd, true) + NOISE * rng.standard_normal(q.shape)
    vc = identify(robot, q, qd, qdd, tau, method="ols", friction="viscous_coulomb")
    st = identify(robot, q, qd, qdd, tau, method="ols", friction="stribeck")
    assert st.stribeck is not None and st.stribeck.shape == (6, 5)
    # the Stribeck model explains what viscous + Coulomb cannot: residual down to the noise level
    assert np.all(st.residual_rms < vc.residual_rms)
    assert np.allclose(st.residual_rms, NOISE, rtol=0.15), st.residual_rms
    v = np.linspace(-2, 2, 401)[:, None] * np.ones(6)
    assert np.allclose(st.friction_torque(v), stribeck_torque(v, true), atol=0.1 * true[:, 1].max())
    # on the proximal joints (large friction, well excited) the static peak is found
    assert np.allclose(st.stribeck[:3, 1], true[:3, 1], rtol=0.15), st.stribeck
