"""Base parameters by QR with column pivoting."""

from __future__ import annotations

import numpy as np

from identification.base import base_parameters, random_states
from identification.cura6 import cura6
from identification.regressor import stack, torque_regressor


def test_cura6_base_parameter_counts():
    robot = cura6()
    assert base_parameters(robot).rank == 36
    assert base_parameters(robot, friction=("fv", "fc")).rank == 48


def test_rank_is_insensitive_to_tolerance_over_decades():
    robot = cura6()
    assert {base_parameters(robot, rank_rtol=t).rank for t in (1e-6, 1e-8, 1e-10)} == {36}


def test_base_regressor_reproduces_torques(rng):
    robot = cura6(payload=2.0)
    bp = base_parameters(robot, friction=("fv", "fc"))
    q, qd, qdd = random_states(robot, 300, seed=7)
    y = torque_regressor(robot, q, qd, qdd, friction=("fv", "fc"))
    theta = np.concatenate([robot.params(), rng.uniform(0.1, 2, 12)])
    tau = y @ theta
    assert np.allclose(bp.reduce(y) @ bp.to_base(theta), tau, atol=1e-9)
    # and the base columns alone are full rank on fresh states
    w = stack(bp.reduce(y))
    assert np.linalg.matrix_rank(w) == bp.rank


def test_base_names_are_readable():
    names = base_parameters(cura6()).base_names()
    assert len(names) == 36 and all(isinstance(n, str) and n for n in names)
