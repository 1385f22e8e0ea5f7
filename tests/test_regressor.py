"""Regressors against Pinocchio: Y @ theta == rnea, Y == computeJointTorqueRegressor, 36x60 structure."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from identification.cura6 import cura6
from identification.parameters import (
    inertia_to_params,
    params_to_inertia,
    pseudo_inertia,
    pseudo_inertia_to_params,
)
from identification.regressor import (
    body_regressor,
    friction_columns,
    observation_matrix,
    project_on_axes,
    torque_regressor,
)
from identification.urdf import from_urdf


def states(rng, n=64):
    return rng.uniform(-np.pi, np.pi, (n, 6)), rng.normal(size=(n, 6)) * 2, rng.normal(size=(n, 6)) * 5


@pytest.mark.parametrize("payload", [None, 3.0])
def test_torque_regressor_times_params_is_rnea(rng, payload):
    robot = cura6(payload=payload)
    q, qd, qdd = states(rng)
    y = torque_regressor(robot, q, qd, qdd)
    assert y.shape == (64, 6, 60)
    assert np.allclose(y @ robot.params(), robot.rnea(q, qd, qdd), atol=1e-10)


def test_torque_regressor_equals_pinocchio(rng):
    robot = cura6()
    q, qd, qdd = states(rng, 16)
    data = robot.model.createData()
    ref = np.stack([pin.computeJointTorqueRegressor(robot.model, data, *s).copy() for s in zip(q, qd, qdd)])
    assert np.allclose(torque_regressor(robot, q, qd, qdd), ref, atol=1e-10)
    # a single sample works too
    assert np.allclose(torque_regressor(robot, q[0], qd[0], qdd[0])[0], ref[0], atol=1e-10)


def test_ur10e_regressor_equals_rnea(ur10e_urdf, rng):
    robot = from_urdf(ur10e_urdf)
    q, qd, qdd = states(rng)
    tau = torque_regressor(robot, q, qd, qdd) @ robot.params()
    assert np.allclose(tau, robot.rnea(q, qd, qdd), atol=1e-9)


def test_body_regressor_equals_pinocchio(rng):
    v = rng.normal(size=(8, 6))
    a = rng.normal(size=(8, 6))
    k = body_regressor(v[:, :3], v[:, 3:], a[:, :3], a[:, 3:])
    for i in range(8):
        ref = pin.bodyRegressor(pin.Motion(v[i]), pin.Motion(a[i]))
        assert np.allclose(k[i], ref, atol=1e-12)


def test_observation_matrix_structure_and_projection(rng):
    robot = cura6(payload=1.0)
    q, qd, qdd = states(rng, 32)
    obs = observation_matrix(robot, q, qd, qdd)
    assert obs.shape == (32, 36, 60)
    for i in range(6):  # upper block-triangular: joint i's wrench carries no parameter of bodies before i
        assert np.all(obs[:, 6 * i : 6 * i + 6, : 10 * i] == 0)
        assert np.abs(obs[:, 6 * i : 6 * i + 6, 10 * i : 10 * i + 10]).max() > 0
    # projecting block i on joint axis i gives torque row i
    assert np.allclose(project_on_axes(robot, obs), torque_regressor(robot, q, qd, qdd), atol=1e-12)
    # the wrench of joint i equals Pinocchio's RNEA joint force f_i (expressed in joint frame i)
    data = robot.model.createData()
    theta = robot.params()
    for k in range(4):
        pin.rnea(robot.model, data, q[k], qd[k], qdd[k])
        for i in range(6):
            assert np.allclose(obs[k, 6 * i : 6 * i + 6] @ theta, data.f[i + 1].vector, atol=1e-9)


def test_friction_columns(rng):
    qd = rng.normal(size=(10, 6))
    qdd = rng.normal(size=(10, 6))
    f = friction_columns(qd, qdd, ("fv", "fc", "fo", "ia"), coulomb_eps=0.0)
    assert f.shape == (10, 6, 24)
    theta = rng.uniform(0, 1, 24)
    tau = f @ theta
    t = theta.reshape(6, 4)
    assert np.allclose(tau, t[:, 0] * qd + t[:, 1] * np.sign(qd) + t[:, 2] + t[:, 3] * qdd)
    with pytest.raises(ValueError, match="unknown friction"):
        friction_columns(qd, qdd, ("fv", "stiction"))
    y = torque_regressor(cura6(), *states(rng, 10), friction=("fv", "fc"))
    assert y.shape == (10, 6, 72)


def test_parameter_converters_round_trip(rng):
    for _ in range(10):
        inertia = pin.Inertia.Random()
        p = inertia_to_params(inertia)
        assert np.allclose(p, inertia.toDynamicParameters(), atol=1e-12)  # Pinocchio's own order
        back = params_to_inertia(p)
        assert np.allclose(back.matrix(), inertia.matrix(), atol=1e-12)
        assert np.allclose(pseudo_inertia_to_params(pseudo_inertia(p)), p, atol=1e-12)
    for _ in range(10):  # a real body (a box somewhere, turned) is physically consistent: J is PSD
        box = pin.Inertia.FromBox(rng.uniform(0.1, 5), *rng.uniform(0.01, 0.5, 3)).se3Action(pin.SE3.Random())
        assert np.linalg.eigvalsh(pseudo_inertia(inertia_to_params(box)))[0] >= -1e-12
    # a point mass's pseudo-inertia has rank 1; a negative mass is not consistent
    point = np.array([2.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.02])
    assert np.linalg.matrix_rank(pseudo_inertia(point), tol=1e-9) == 1
    assert np.linalg.eigvalsh(pseudo_inertia(-point))[0] < 0


def test_bad_shapes_are_clear_errors():
    with pytest.raises(ValueError, match=r"q must have shape \(N, 6\)"):
        torque_regressor(cura6(), np.zeros((4, 5)), np.zeros((4, 6)), np.zeros((4, 6)))
