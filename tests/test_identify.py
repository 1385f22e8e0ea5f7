"""Identification on simulated CURA6 data from known parameters + noise (FloBaRoID-style checks)."""

from __future__ import annotations

import numpy as np
import pytest

from identification.cura6 import cura6
from identification.friction import get_friction_model
from identification.identify import METHODS, Layout, identify, structural_base
from identification.parameters import N_INERTIAL, min_pseudo_inertia_eigs
from identification.payload import identify_payload
from identification.robot import Payload
from identification.urdf import from_urdf

NOISE = np.array([0.5, 0.5, 0.4, 0.1, 0.1, 0.1])  # Nm, per joint (close to the UR10e at rest)
FV = np.array([2.0, 2.0, 1.5, 0.5, 0.5, 0.3])  # Nm s/rad
FC = np.array([3.0, 3.0, 2.0, 1.0, 1.0, 0.5])  # Nm
FO = np.array([0.2, -0.3, 0.1, 0.05, -0.05, 0.02])  # Nm


def fourier_trajectory(robot, n_samples: int = 2000, period: float = 10.0, harmonics: int = 5, seed: int = 3,
                       cycles: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random finite Fourier series (Swevers form) with analytic derivatives, scaled into the limits."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, cycles * period, n_samples, endpoint=False)
    w = 2 * np.pi / period
    k = np.arange(1, harmonics + 1)
    q = np.zeros((n_samples, robot.n))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    for j in range(robot.n):
        a, b = rng.standard_normal(harmonics), rng.standard_normal(harmonics)
        s, c = np.sin(np.outer(t, w * k)), np.cos(np.outer(t, w * k))
        qj = s @ (a / (w * k)) - c @ (b / (w * k))
        qdj = c @ a + s @ b
        qddj = -s @ (a * w * k) + c @ (b * w * k)
        scale = min(0.6 * robot.qd_max[j] / np.abs(qdj).max(), 0.6 * robot.qdd_max[j] / np.abs(qddj).max(),
                    1.2 / np.abs(qj).max())
        q[:, j], qd[:, j], qdd[:, j] = scale * qj, scale * qdj, scale * qddj
    robot.check_limits(q, qd, qdd)
    return q, qd, qdd


def true_robot():
    """CURA6 with parameters off the nominal ones, still physical: the one perturbation of the project
    (:func:`identification.identify.perturbed_robot`: masses +-15 %, COM +-2 cm, inertias +-25 %)."""
    from identification.identify import perturbed_robot

    return perturbed_robot(cura6(), seed=11)


def simulate(robot, q, qd, qdd, seed: int = 5, noise: np.ndarray = NOISE) -> np.ndarray:
    """Rigid body + viscous/Coulomb/offset friction + Gaussian noise [Nm]."""
    rng = np.random.default_rng(seed)
    tau = robot.rnea(q, qd, qdd) + FV * qd + FC * np.tanh(qd / 0.01) + FO
    return tau + noise * rng.standard_normal(tau.shape)


@pytest.fixture(scope="module")
def data():
    truth = true_robot()
    q, qd, qdd = fourier_trajectory(truth)
    return truth, q, qd, qdd, simulate(truth, q, qd, qdd)


def true_full_vector(truth) -> np.ndarray:
    return np.concatenate([truth.params(), np.column_stack([FV, FC, FO]).ravel()])


@pytest.mark.parametrize("method", ["ols", "wls"])
def test_base_parameters_recovered_within_standard_errors(data, method):
    truth, q, qd, qdd, tau = data
    model = identify(cura6(), q, qd, qdd, tau, method=method, friction="viscous_coulomb")
    true_base = model.base.to_base(true_full_vector(truth))
    z = (model.theta_base - true_base) / model.theta_base_se
    assert model.base.rank == 54  # 36 inertial + 18 friction
    assert np.mean(np.abs(z) < 4) >= 0.95, np.round(z, 1)
    assert np.mean(np.abs(z) < 2) >= 0.8, np.round(z, 1)  # the errors are of the size the model says
    # residual at the noise level
    assert np.allclose(model.residual_rms, NOISE, rtol=0.08), model.residual_rms
    pred = model.predict(q, qd, qdd)
    assert pred.shape == tau.shape
    assert np.allclose(np.sqrt(np.mean((pred - tau) ** 2, axis=0)), model.residual_rms, rtol=1e-6)
    with pytest.raises(ValueError, match="lmi"):
        model.to_urdf()


def test_wls_estimates_per_joint_noise(data):
    truth, q, qd, qdd, tau = data
    model = identify(cura6(), q, qd, qdd, tau, method="wls")
    assert np.allclose(1.0 / model.weights, NOISE, rtol=0.1)
    ols = identify(cura6(), q, qd, qdd, tau, method="ols")
    # weighting by the noise makes the wrist parameters (quiet joints) more precise
    assert np.median(model.theta_base_se / ols.theta_base_se) < 1.0


def test_lmi_is_physically_consistent_and_fits(data, tmp_path):
    truth, q, qd, qdd, tau = data
    model = identify(cura6(), q, qd, qdd, tau, method="lmi", friction="viscous_coulomb")
    theta = model.standard_params()
    n = model.layout.n
    assert np.all(min_pseudo_inertia_eigs(theta, n) >= -1e-9)
    assert np.all(model.min_pseudo_inertia_eigs() >= -1e-9)
    assert np.all(theta[::N_INERTIAL][:n] > 0)
    f = model.friction_coeffs
    assert np.all(f[:, :2] >= 0)
    assert np.allclose(f[:, 0], FV, rtol=0.1, atol=0.05) and np.allclose(f[:, 1], FC, rtol=0.1, atol=0.1)
    assert np.allclose(model.residual_rms, NOISE, rtol=0.08), model.residual_rms
    assert model.info["solver"] == "CLARABEL" and model.info["status"].startswith("optimal")
    # the base parameters of the consistent solution agree with OLS within its errors (the truth is feasible)
    ols = identify(cura6(), q, qd, qdd, tau, method="ols")
    assert np.mean(np.abs(model.theta_base - ols.theta_base) < 4 * ols.theta_base_se) >= 0.9
    # URDF round trip: the written model has the identified inertias
    path = tmp_path / "identified.urdf"
    model.to_urdf(path)
    back = from_urdf(path)
    assert np.allclose(back.params(), theta, atol=1e-9)
    assert np.allclose(back.rnea(q[:50], qd[:50], qdd[:50]),
                       model.identified_robot().rnea(q[:50], qd[:50], qdd[:50]), atol=1e-8)


def test_lmi_regulariser_pulls_unidentifiable_directions_to_the_prior(data):
    truth, q, qd, qdd, tau = data
    prior = cura6()
    model = identify(prior, q, qd, qdd, tau, method="lmi", friction="viscous_coulomb")
    strong = identify(prior, q, qd, qdd, tau, method="lmi", friction="viscous_coulomb", regularization=1e5)
    d_weak = np.linalg.norm(model.standard_params() - prior.params())
    d_strong = np.linalg.norm(strong.standard_params() - prior.params())
    assert d_strong < d_weak
    # a strong pull toward a wrong prior costs torque fit; the default one does not
    assert strong.residual_rms.sum() > model.residual_rms.sum()


def test_rotor_inertia_columns_are_nonnegative_and_found():
    truth = cura6()
    q, qd, qdd = fourier_trajectory(truth, seed=4)
    ia = np.array([0.0, 0.2, 0.15, 0.05, 0.05, 0.05])
    rng = np.random.default_rng(2)
    tau = truth.rnea(q, qd, qdd) + FV * qd + FC * np.tanh(qd / 0.01) + ia * qdd
    tau += NOISE * rng.standard_normal(tau.shape)
    model = identify(truth, q, qd, qdd, tau, method="lmi", rotor_inertia=True)
    got = model.theta[model.layout.rotor_slice]
    assert np.all(got >= -1e-9)
    # joint 1's rotor inertia is not separable from Izz1 (both multiply qdd1); the others are, weakly for
    # joint 2 (its Izz2 also enters joint 1's row, which is what separates the two)
    assert np.allclose(got[1:], ia[1:], rtol=0.2), got
    assert np.allclose(model.residual_rms, NOISE, rtol=0.1)


def test_payload_recovered_within_5_percent():
    robot = cura6()
    q, qd, qdd = fourier_trajectory(robot, seed=6)
    payload = Payload(2.5, com=(0.01, -0.02, 0.07))
    unloaded = (q, qd, qdd, simulate(robot, q, qd, qdd, seed=1))
    loaded = (q, qd, qdd, simulate(robot.with_payload(payload), q, qd, qdd, seed=2))
    est = identify_payload(robot, unloaded, loaded)
    assert abs(est.mass - payload.mass) < 0.05 * payload.mass
    assert abs(est.mass - payload.mass) < 5 * est.mass_se + 0.01
    assert np.linalg.norm(est.com - np.asarray(payload.com)) < 0.05 * np.linalg.norm(payload.com)
    assert np.allclose(est.residual_rms, NOISE, rtol=0.1)


def test_bad_arguments_are_named(data):
    truth, q, qd, qdd, tau = data
    with pytest.raises(ValueError, match="unknown identification method 'svd'"):
        identify(cura6(), q, qd, qdd, tau, method="svd")
    with pytest.raises(ValueError, match="unknown friction model"):
        identify(cura6(), q, qd, qdd, tau, friction="lugre")
    with pytest.raises(ValueError, match=r"tau must have shape"):
        identify(cura6(), q, qd, qdd, tau[:, :5])
    bad = tau.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ValueError, match="sample 7"):
        identify(cura6(), q, qd, qdd, bad, method="ols")
    with pytest.raises(ValueError, match="too few samples"):
        identify(cura6(), q[:5], qd[:5], qdd[:5], tau[:5], method="ols")
    assert set(METHODS) == {"ols", "wls", "lmi"}


def test_compression_matches_the_raw_least_squares(data):
    truth, q, qd, qdd, tau = data
    layout = Layout(6, get_friction_model("viscous_coulomb"), False, 0.01)
    base = structural_base(cura6(), layout)
    w = layout.regressor(cura6(), q, qd, qdd)[:, :, base.base_idx].reshape(-1, base.rank)
    x_raw = np.linalg.lstsq(w, tau.ravel(), rcond=None)[0]
    model = identify(cura6(), q, qd, qdd, tau, method="ols", chunk=333)
    assert np.allclose(model.theta_base, x_raw, rtol=1e-7, atol=1e-9)
