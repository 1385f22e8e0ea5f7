"""Robot models: CURA6 from Table I against a plain numpy MDH product, payload, URDF round trip and errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from identification.cura6 import CURA6_MDH, cura6, model_from_mdh
from identification.robot import Payload
from identification.urdf import from_urdf


def mdh_numpy(alpha: float, a: float, d: float, theta: float) -> np.ndarray:
    """Craig's modified DH transform written out by hand (independent of identification.robot)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0, 0, 0, 1],
        ]
    )


def test_cura6_forward_kinematics_matches_table_i(rng):
    robot = cura6()
    data = robot.model.createData()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.forwardKinematics(robot.model, data, q)
        t = np.eye(4)
        for i, (alpha, a, d, off) in enumerate(CURA6_MDH):
            t = t @ mdh_numpy(np.deg2rad(alpha), a, d, q[i] + np.deg2rad(off))
            assert np.allclose(data.oMi[i + 1].homogeneous, t, atol=1e-12)


def test_cura6_facts():
    robot = cura6()
    assert robot.n == 6
    assert np.allclose(robot.drive_gain, [19, 19, 19, 11, 11, 11])  # K1 * K2 of Eq. (2)
    assert np.all(robot.q_min < 0) and np.all(robot.q_max > 0)
    assert np.all(robot.qd_max > 0) and np.all(robot.qdd_max > 0) and np.all(robot.tau_max > 0)
    # joint 1 is vertical: no gravity torque in any posture
    tau = robot.rnea(np.array([0.3, -1.0, 0.5, 0.2, 0.1, 0.0]), np.zeros(6), np.zeros(6))
    assert abs(tau[0]) < 1e-9
    # stretched horizontally with a 5 kg payload, joint 2 holds ~ (arm + payload) moment: 80..200 Nm plausible
    tau = cura6(payload=5.0).rnea(np.array([0.0, -np.pi / 2, 0, 0, 0, 0]), np.zeros(6), np.zeros(6))
    assert 80 < abs(tau[1]) < 200


def test_payload_adds_point_mass_at_flange(rng):
    base, loaded = cura6(), cura6(payload=Payload(2.0, com=(0.0, 0.0, 0.05), size=(0, 0, 0)))
    q = rng.uniform(-2, 2, 6)
    zero = np.zeros(6)
    # static torque difference == Jacobian^T of the payload point times its weight
    data = base.model.createData()
    pin.forwardKinematics(base.model, data, q)
    pin.computeJointJacobians(base.model, data, q)
    frame = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.05]))
    j6 = pin.getJointJacobian(base.model, data, 6, pin.LOCAL_WORLD_ALIGNED)
    lever = data.oMi[6].rotation @ frame.translation
    jp = j6[:3] - np.cross(lever, j6[3:].T).T  # linear Jacobian of the payload point
    expected = jp.T @ np.array([0, 0, 2.0 * 9.81])
    assert np.allclose(loaded.rnea(q, zero, zero) - base.rnea(q, zero, zero), expected, atol=1e-9)
    # replacing the payload, not stacking it
    assert np.allclose(loaded.with_payload(0.0).params(), base.params(), atol=1e-12)


def test_urdf_round_trip(tmp_path, rng):
    robot = cura6(payload=1.5)
    path = tmp_path / "cura6.urdf"
    robot.to_urdf(path)
    back = from_urdf(path)
    assert back.n == 6
    q, qd, qdd = rng.normal(size=(3, 50, 6))
    assert np.allclose(robot.rnea(q, qd, qdd), back.rnea(q, qd, qdd), atol=1e-9)
    assert np.allclose(back.q_max, robot.q_max) and np.allclose(back.tau_max, robot.tau_max)


def test_ur10e_urdf_loads(ur10e_urdf, tmp_path, rng):
    robot = from_urdf(ur10e_urdf, drive_gain=[10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232])
    assert robot.n == 6
    assert robot.joint_names[0] == "shoulder_pan_joint"
    assert np.allclose(robot.tau_max, [330, 330, 150, 54, 54, 54])
    path = tmp_path / "ur10e_export.urdf"
    robot.to_urdf(path)
    back = from_urdf(path)
    q, qd, qdd = rng.normal(size=(3, 20, 6))
    assert np.allclose(robot.rnea(q, qd, qdd), back.rnea(q, qd, qdd), atol=1e-9)


def test_malformed_urdf_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ValueError, match="bad.urdf"):
        from_urdf(bad)
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        from_urdf(tmp_path / "missing.urdf")


def test_dh_table_of_wrong_shape_is_a_clear_error():
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        model_from_mdh(np.zeros((6, 3)), [{}] * 6)
    with pytest.raises(ValueError, match="6 rows but 5"):
        model_from_mdh(CURA6_MDH, [dict(mass=1.0, radius=0.1, frac=0.5)] * 5)


def test_limit_check_names_joint_and_sample():
    robot = cura6()
    q = np.zeros((3, 6))
    q[2, 4] = 10.0
    with pytest.raises(ValueError, match="joint 5 position 10 at sample 2"):
        robot.check_limits(q)
