"""Friction: one vocabulary for identify and base_parameters, and polynomial models that do not extrapolate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from identification.base import base_parameters
from identification.cura6 import cura6
from identification.excitation import random_feasible_trajectory
from identification.friction import (
    FRICTION_MODELS,
    JointFriction,
    friction_model,
    friction_model_name,
    get_friction_model,
    stribeck_torque,
)
from identification.identify import Layout, identify, structural_base
from identification.parameters import parameter_names

NOISE = np.array([0.5, 0.5, 0.4, 0.1, 0.1, 0.1])  # Nm
#: Stribeck + viscous + offset truth per joint: fc, fs, vs, fv, fo (the twin's kind of friction)
STRIBECK = np.column_stack([[3, 3, 2, 1, 1, 0.5], [4.5, 4.5, 3, 1.5, 1.5, 0.8], [0.1] * 6,
                            [2, 2, 1.5, 0.5, 0.5, 0.3], [0.2, -0.3, 0.1, 0.05, -0.05, 0.02]])


@pytest.fixture(scope="module")
def slow_run():
    """CURA6 on a trajectory at half the feasible amplitude (so the test velocities can be 2x beyond it)."""
    robot = cura6()
    traj = random_feasible_trajectory(robot, harmonics=5, rng=np.random.default_rng(3), fill=0.5)
    q, qd, qdd = traj.sample(np.arange(2000) / 100.0)
    tau = robot.rnea(q, qd, qdd) + stribeck_torque(qd, STRIBECK)
    tau += NOISE * np.random.default_rng(0).standard_normal(q.shape)
    return robot, q, qd, qdd, tau


@pytest.fixture(scope="module")
def fits(slow_run):
    robot, q, qd, qdd, tau = slow_run
    return (identify(robot, q, qd, qdd, tau, friction="cubic"),
            identify(robot, q, qd, qdd, tau, friction="viscous_coulomb"))


def test_cubic_records_its_training_velocity_range(slow_run, fits):
    _, _, qd, _, _ = slow_run
    cubic, vc = fits
    assert np.array_equal(cubic.friction_velocity_range, np.column_stack([qd.min(axis=0), qd.max(axis=0)]))
    assert cubic.info["friction_velocity_range"] == cubic.friction_velocity_range.tolist()
    assert vc.friction_velocity_range is None  # nothing polynomial to clamp


def test_cubic_equals_the_raw_polynomial_inside_the_range(slow_run, fits):
    robot, q, qd, qdd, _ = slow_run
    cubic, _ = fits
    lo, hi = cubic.friction_velocity_range.T
    v = lo + np.linspace(0.0, 1.0, 101)[:, None] * (hi - lo)
    fm, c, eps = cubic.layout.friction, cubic.friction_coeffs, cubic.layout.coulomb_eps
    assert np.array_equal(cubic.friction_torque(v), fm.torque(v, c, eps, velocity_range=None))
    # and so do the predictions on the training data (the range is the data's)
    raw = replace(cubic, friction_velocity_range=None, info={})
    assert np.array_equal(cubic.predict(q, qd, qdd), raw.predict(q, qd, qdd))


def test_cubic_beyond_the_range_stays_near_viscous_coulomb(fits):
    cubic, vc = fits
    fm, c, eps = cubic.layout.friction, cubic.friction_coeffs, cubic.layout.coulomb_eps
    vr = cubic.friction_velocity_range
    for side in (0, 1):
        v = 2.0 * vr[:, side][None, :]  # twice the training velocity, each joint and sign
        guarded, ref = cubic.friction_torque(v), vc.friction_torque(v)
        raw = fm.torque(v, c, eps, velocity_range=None)
        assert np.all(np.abs(guarded - ref) <= 0.3 * np.abs(ref) + 0.5), (guarded, ref)
        assert np.max(np.abs(raw - ref)) > 3 * np.max(np.abs(guarded - ref))  # the unguarded cubic runs away
    # beyond the range the polynomial terms are constant: the curve continues with the viscous slope c1 >= 0
    hi = vr[:, 1]
    d = (cubic.friction_torque((3 * hi)[None, :]) - cubic.friction_torque((2 * hi)[None, :]))[0]
    assert np.allclose(d, c[:, 1] * hi, atol=1e-9) and np.all(c[:, 1] >= 0)


def test_the_clamp_survives_a_state_round_trip_through_info(slow_run, fits):
    robot, q, qd, qdd, _ = slow_run
    cubic, _ = fits
    rebuilt = replace(cubic, friction_velocity_range=None)  # what a saved state without the field gives back
    v = 2.5 * np.abs(cubic.friction_velocity_range).max(axis=1)[None, :]
    assert np.array_equal(rebuilt.friction_torque(v), cubic.friction_torque(v))
    jf = cubic.joint_friction()
    assert isinstance(jf, JointFriction) and np.array_equal(jf.torque(v), cubic.friction_torque(v))


def test_one_vocabulary_for_identify_and_base_parameters():
    robot = cura6()
    # every registry name is accepted by both, with the same base parameters
    for name in FRICTION_MODELS:
        fm = get_friction_model(name)
        bp = base_parameters(robot, name)
        assert list(bp.names) == parameter_names(robot.n) + fm.names(robot.n)
        assert bp.rank == structural_base(robot, Layout(robot.n, fm, False, 0.01)).rank
    assert base_parameters(robot, "viscous_coulomb").rank == 54
    assert base_parameters(robot, "viscous_coulomb_offset").names == base_parameters(robot, "viscous_coulomb").names
    assert base_parameters(robot, "viscous_coulomb", rotor_inertia=True).names[-1] == "ia6"
    # the older kind tuples: same base parameters as the model they name, and mapped onto the registry
    assert base_parameters(robot, ("fv", "fc", "fo")).rank == 54
    assert base_parameters(robot, ("fv", "fc", "fo")).names == base_parameters(robot, "viscous_coulomb").names
    assert friction_model(("fc", "fv", "fo")) == (get_friction_model("viscous_coulomb"), False)
    assert friction_model(("fv", "fo", "ia")) == (get_friction_model("viscous"), True)
    assert friction_model(()) == (get_friction_model("none"), False)
    custom, _ = friction_model(("fv", "fc"))
    assert custom.name == "columns(fv,fc)" and custom.kinds == ("fv", "fc")
    assert friction_model_name(("fv", "fc", "fo")) == "viscous_coulomb" and friction_model_name(("fv",)) is None
    with pytest.raises(ValueError, match="unknown friction column kind"):
        friction_model(("fv", "dahl"))


def test_identify_accepts_the_tuple_form(slow_run):
    robot, q, qd, qdd, tau = slow_run
    by_name = identify(robot, q, qd, qdd, tau, method="ols", friction="viscous_coulomb")
    by_kinds = identify(robot, q, qd, qdd, tau, method="ols", friction=("fv", "fc", "fo"))
    assert by_kinds.friction == "viscous_coulomb"
    assert np.array_equal(by_kinds.theta_base, by_name.theta_base)
    with_ia = identify(robot, q, qd, qdd, tau, method="ols", friction=("fv", "fc", "fo", "ia"))
    assert with_ia.layout.rotor_inertia and with_ia.names[-1] == "ia6"
