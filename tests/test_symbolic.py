"""CasADi SX regressors against the numeric ones and Pinocchio (values and derivatives)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from identification.cura6 import cura6
from identification.regressor import observation_matrix, project_on_axes, torque_regressor
from identification.symbolic import (
    evaluate,
    observation_matrix_function,
    torque_regressor_function,
    torque_regressor_sx,
)
from identification.urdf import from_urdf

ALL_KINDS = ("fv", "fc", "fo", "ia")


def states(rng, n=32, dof=6):
    return rng.uniform(-np.pi, np.pi, (n, dof)), rng.normal(size=(n, dof)) * 2, rng.normal(size=(n, dof)) * 5


@pytest.mark.parametrize("payload", [None, 2.5])
@pytest.mark.parametrize("friction", [(), ("fv", "fc"), ALL_KINDS])
def test_torque_regressor_equals_numeric(rng, payload, friction):
    robot = cura6(payload=payload)
    q, qd, qdd = states(rng)
    fun = torque_regressor_function(robot, friction=friction)
    y = evaluate(fun, q, qd, qdd)
    assert y.shape == (32, 6, 60 + 6 * len(friction))
    np.testing.assert_allclose(y, torque_regressor(robot, q, qd, qdd, friction=friction), rtol=0, atol=1e-10)


def test_torque_regressor_equals_pinocchio_and_rnea(rng):
    robot = cura6(payload=1.0)
    q, qd, qdd = states(rng, 16)
    y = evaluate(torque_regressor_function(robot), q, qd, qdd)
    data = robot.model.createData()
    for k in range(16):
        ref = pin.computeJointTorqueRegressor(robot.model, data, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(y[k], ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(y @ robot.params(), robot.rnea(q, qd, qdd), rtol=0, atol=1e-9)


def test_ur10e_urdf_equals_pinocchio(rng, ur10e_urdf):
    robot = from_urdf(ur10e_urdf)
    q, qd, qdd = states(rng, 16, robot.n)
    fun = torque_regressor_function(robot)
    y = evaluate(fun, q, qd, qdd)
    data = robot.model.createData()
    for k in range(16):
        ref = pin.computeJointTorqueRegressor(robot.model, data, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(y[k], ref, rtol=0, atol=1e-10)
    h = evaluate(observation_matrix_function(robot), q, qd, qdd)
    np.testing.assert_allclose(h, observation_matrix(robot, q, qd, qdd), rtol=0, atol=1e-10)


def test_observation_matrix_equals_numeric_and_is_upper_block_triangular(rng):
    robot = cura6()
    q, qd, qdd = states(rng)
    fun = observation_matrix_function(robot)
    h = evaluate(fun, q, qd, qdd)
    assert h.shape == (32, 36, 60)
    np.testing.assert_allclose(h, observation_matrix(robot, q, qd, qdd), rtol=0, atol=1e-10)
    # structurally zero below the block diagonal: joint i's wrench does not depend on bodies before i
    pattern = np.array(fun.sparsity_out(0))
    for i in range(6):
        assert not pattern[6 * i : 6 * i + 6, : 10 * i].any()
        assert pattern[6 * i : 6 * i + 6, 10 * i :].any()
    # block i projected on joint axis i is torque row i
    np.testing.assert_allclose(project_on_axes(robot, h), torque_regressor(robot, q, qd, qdd), rtol=0, atol=1e-10)


def test_derivatives_equal_pinocchio_rnea_derivatives(rng):
    """AD through the SX regressor (what IPOPT uses) == Pinocchio's analytic RNEA derivatives."""
    robot = cura6()
    theta = robot.params()
    qs, qds, qdds = (ca.SX.sym(n, 6) for n in ("q", "qd", "qdd"))
    tau = torque_regressor_sx(robot, qs, qds, qdds) @ ca.DM(theta)
    jac = ca.Function("tau_jacobians", [qs, qds, qdds], [ca.jacobian(tau, qs), ca.jacobian(tau, qds)])
    data = robot.model.createData()
    q, qd, qdd = states(rng, 4)
    for k in range(4):
        dq, dv, _ = pin.computeRNEADerivatives(robot.model, data, q[k], qd[k], qdd[k])
        jq, jv = jac(q[k], qd[k], qdd[k])
        np.testing.assert_allclose(np.asarray(jq), dq, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(jv), dv, rtol=0, atol=1e-9)


def test_callable_on_mx_and_column_selection(rng):
    robot = cura6()
    cols = [0, 5, 17, 59]
    fun = torque_regressor_function(robot, columns=cols)
    q = ca.MX.sym("q", 6)
    composed = ca.Function("c", [q], [fun(q, 2 * q, -q)])
    x = rng.normal(size=6)
    ref = torque_regressor(robot, x, 2 * x, -x)[0][:, cols]
    np.testing.assert_allclose(np.asarray(composed(x)), ref, rtol=0, atol=1e-10)


def test_wrong_symbol_shape_raises():
    with pytest.raises(ValueError, match="shape"):
        torque_regressor_sx(cura6(), ca.SX.sym("q", 5), ca.SX.sym("qd", 6), ca.SX.sym("qdd", 6))
