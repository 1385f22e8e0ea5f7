"""LMI identification with physical bounds, the prior-weight sweep, and the relative-error metric."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.tools.prior_sweep import prior_weight_sweep
from identification.cura6 import cura6
from identification.excitation import random_feasible_trajectory
from identification.identify import (
    DEFAULT_COM_HALF_WIDTH,
    SWEEP_NOISE,
    PhysicalBounds,
    identify,
    perturbed_robot,
    physical_bounds,
    relative_error_pct,
    simulate_run,
)
from identification.parameters import N_INERTIAL
from identification.robot import Payload

NOISE = np.asarray(SWEEP_NOISE)


def coms(theta: np.ndarray, n: int) -> np.ndarray:
    """COM (n, 3) [m] of each body of standard parameters ``theta``."""
    t = np.asarray(theta)[: N_INERTIAL * n].reshape(n, N_INERTIAL)
    return t[:, 1:4] / t[:, :1]


def outside(c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Distance [m] of point ``c`` from the box ``[lo, hi]`` (0 inside)."""
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - c, c - hi))))


@pytest.fixture(scope="module")
def weak_run():
    """A weakly exciting run (30 % of the feasible amplitude) of a perturbed CURA6, UR10e-like noise."""
    nominal = cura6()
    truth = perturbed_robot(nominal, 0)
    traj = random_feasible_trajectory(nominal, harmonics=5, rng=np.random.default_rng(1), fill=0.3)
    q, qd, qdd = traj.sample(np.arange(2000) / 100.0)
    return nominal, truth, q, qd, qdd, simulate_run(truth, q, qd, qdd, seed=1)


def test_bounds_keep_the_last_link_inside_its_box_at_the_noise_level(weak_run):
    nominal, truth, q, qd, qdd, tau = weak_run
    bounds = physical_bounds(nominal)
    free = identify(nominal, q, qd, qdd, tau, method="lmi", regularization=0.0)
    bounded = identify(nominal, q, qd, qdd, tau, method="lmi", regularization=0.0, bounds="default")
    n = nominal.n
    c_free, c_bnd = coms(free.standard_params(), n), coms(bounded.standard_params(), n)
    # without bounds (no prior weight, weak excitation) the last link's COM ends up far outside its link ...
    assert outside(c_free[-1], bounds.com_min[-1], bounds.com_max[-1]) > 0.5, c_free[-1]
    assert free.standard_params()[::N_INERTIAL].max() > 100  # ... and two links weigh hundreds of kg
    # ... with them every body is inside its box and within its mass bounds
    assert bounded.info["bounded"] is True and not free.info["bounded"]
    assert bounds.violations(bounded.standard_params(), n) == []
    assert all(outside(c_bnd[k], bounds.com_min[k], bounds.com_max[k]) < 1e-6 for k in range(n))
    # the torque fit does not pay for it: both at the noise level, within 0.5 % of each other
    assert np.allclose(free.residual_rms, NOISE, rtol=0.05), free.residual_rms
    assert np.allclose(bounded.residual_rms, free.residual_rms, rtol=5e-3)
    assert np.all(bounded.min_pseudo_inertia_eigs() >= -1e-9)


def test_each_bound_is_enforced(weak_run):
    nominal, truth, q, qd, qdd, tau = weak_run
    n = nominal.n
    m_true = truth.params()[::N_INERTIAL]
    # a tight total-mass bound around the truth, nothing else
    total = (m_true.sum() - 0.2, m_true.sum() + 0.2)
    got = identify(nominal, q, qd, qdd, tau, regularization=0.0, bounds=PhysicalBounds(total_mass=total))
    assert total[0] - 1e-6 <= got.standard_params()[::N_INERTIAL].sum() <= total[1] + 1e-6
    # per-body masses pinned to the truth
    pinned = PhysicalBounds(mass_min=m_true * 0.99, mass_max=m_true * 1.01)
    got = identify(nominal, q, qd, qdd, tau, regularization=0.0, bounds=pinned)
    assert np.allclose(got.standard_params()[::N_INERTIAL], m_true, rtol=0.0101)
    # a COM box given by hand: the true COM +- 1 cm
    c_true = np.array([truth.model.inertias[j].lever for j in range(1, n + 1)])
    box = np.stack([c_true - 0.01, c_true + 0.01], axis=1)
    got = identify(nominal, q, qd, qdd, tau, bounds=dict(mass_factor=None, total_mass_tol=None, com_box=box))
    assert np.all(np.abs(coms(got.standard_params(), n) - c_true) <= 0.01 + 1e-6)
    with pytest.raises(ValueError, match="method=.lmi. only"):
        identify(nominal, q, qd, qdd, tau, method="ols", bounds="default")
    with pytest.raises(ValueError, match="bounds must be"):
        identify(nominal, q, qd, qdd, tau, bounds="tight")


def test_default_bounds_are_the_documented_ones():
    robot = cura6()
    b = physical_bounds(robot)
    m0 = robot.params()[::N_INERTIAL]
    assert np.allclose(b.mass_min, 0.5 * m0) and np.allclose(b.mass_max, 2.0 * m0)
    assert np.allclose(b.total_mass, (0.8 * m0.sum(), 1.2 * m0.sum()))
    c0 = coms(robot.params(), robot.n)
    # CURA6 has no geometry: the prior's COM +- 0.1 m
    assert np.allclose(b.com_min, c0 - DEFAULT_COM_HALF_WIDTH) and np.allclose(b.com_max, c0 + DEFAULT_COM_HALF_WIDTH)
    assert b.violations(robot.params(), robot.n) == []
    none = physical_bounds(robot, mass_factor=None, total_mass_tol=None, com_box=None)
    assert none.mass_min is None and none.total_mass is None and none.com_min is None


def test_geometry_boxes_hold_the_prior_and_the_payload():
    nominal = cura6()
    boxes = np.stack([np.full((nominal.n, 3), -0.05), np.full((nominal.n, 3), 0.05)], axis=1)
    from dataclasses import replace

    robot = replace(nominal, body_boxes=boxes).with_payload(Payload(2.0, com=(0.0, 0.0, 0.15)))
    b = physical_bounds(robot, com_margin=0.01)
    c0 = coms(robot.params(), robot.n)
    assert np.all(b.com_min <= c0) and np.all(c0 <= b.com_max)  # the prior's COM is always inside
    assert b.com_max[-1, 2] >= 0.15 + 0.04 + 0.01 - 1e-12  # payload box (8 cm edge) on the last body, + margin
    assert np.allclose(b.com_min[0], np.minimum(-0.05, c0[0]) - 0.01)


def test_prior_weight_sweep_reports_held_out_error():
    rows = prior_weight_sweep((0.0, 100.0), n_test=1, fill=0.5)
    assert [r["regularization"] for r in rows] == [0.0, 100.0]
    for r in rows:
        assert r["noise_floor_pct"] > 0 and r["test_rel_err_pct"] >= r["noise_floor_pct"] - 0.05
        assert r["test_rel_err_pct"] < r["noise_floor_pct"] + 0.3  # the fit is at the noise level either way
    assert rows[0]["max_mass_err_pct"] > 100 > rows[1]["max_mass_err_pct"]  # only the prior keeps masses sane


def test_relative_error_against_a_hand_computation():
    tau = np.array([[3.0, 0.0], [0.0, 4.0]])  # ||tau||_F = 5
    pred = np.array([[3.0, 1.0], [0.0, 4.0]])  # error 1 in one entry
    assert relative_error_pct(pred, tau) == pytest.approx(20.0)
    pred = np.array([[2.0, 0.0], [0.0, 2.0]])  # errors -1, -2: ||e||_F = sqrt(5)
    assert relative_error_pct(pred, tau) == pytest.approx(100 * np.sqrt(5) / 5)
    assert relative_error_pct(tau, tau) == 0.0
    with pytest.raises(ValueError, match="equal shapes"):
        relative_error_pct(pred[:1], tau)
    with pytest.raises(ValueError, match="all zero"):
        relative_error_pct(pred, np.zeros_like(tau))
