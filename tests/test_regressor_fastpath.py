"""The compiled fast path of the regressors against independent oracles.

Oracles: ``pinocchio.computeJointTorqueRegressor`` (per sample) and the numpy reference of
:mod:`identification.regressor`. "Exact" means equal to 1e-12 relative to the largest entry (observed ~1e-15).
The fast path needs a C compiler: without one the fast-path tests skip with that reason (under ``CI=true``, where a
compiler is always present, they fail instead); the fallback itself is tested without a compiler too.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pinocchio as pin
import pytest

from identification import _fast
from identification import regressor as reg
from identification.cura6 import cura6
from identification.urdf import from_urdf
from tests.conftest import require

TOL = 1e-12  # relative to max |entry|


def assert_exact(actual: np.ndarray, expected: np.ndarray) -> None:
    assert actual.shape == expected.shape
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0.0, atol=TOL * scale)


@pytest.fixture(scope="module")
def kernel():
    lib = _fast.kernel()
    if lib is None and os.environ.get("TORQUEBENCH_NO_C"):  # the user switched the kernel off: a plain skip
        pytest.skip("TORQUEBENCH_NO_C is set: the compiled regressor is off")
    require(lib is not None, f"compiled regressor unavailable: {_fast.unavailable_reason()}")
    return lib


def random_states(rng: np.random.Generator, n_samples: int, n: int = 6):
    return (rng.uniform(-np.pi, np.pi, (n_samples, n)), rng.normal(size=(n_samples, n)) * 2.0,
            rng.normal(size=(n_samples, n)) * 5.0)


def pin_regressor(model: pin.Model, q, qd, qdd) -> np.ndarray:
    data = model.createData()
    return np.stack([pin.computeJointTorqueRegressor(model, data, *s).copy() for s in zip(q, qd, qdd)])


def unaligned_arm(rng: np.random.Generator, n: int = 5) -> pin.Model:
    """A serial arm with random placements, random (unaligned, RX, RY) axes and random inertias."""
    model = pin.Model()
    parent = 0
    for i in range(n):
        kind = i % 3
        if kind == 0:
            axis = rng.normal(size=3)
            joint = pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))
        else:
            joint = pin.JointModelRX() if kind == 1 else pin.JointModelRY()
        parent = model.addJoint(parent, joint, pin.SE3.Random(), f"j{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    return model


@pytest.mark.parametrize("payload", [None, 3.5])
@pytest.mark.parametrize("n_samples", [1, 3000])
def test_fast_torque_regressor_equals_pinocchio_and_reference(kernel, rng, payload, n_samples):
    robot = cura6(payload=payload)
    q, qd, qdd = random_states(rng, n_samples)
    fast = reg.torque_regressor(robot, q, qd, qdd)
    ref = reg._torque_regressor_numpy(reg.chain_of(robot), q, qd, qdd)
    assert_exact(fast, ref)
    k = slice(0, min(n_samples, 300))  # the per-sample Pinocchio loop on a subset keeps the test short
    assert_exact(fast[k], pin_regressor(robot.model, q[k], qd[k], qdd[k]))
    assert np.allclose(fast @ robot.params(), robot.rnea(q, qd, qdd), atol=1e-9)


def test_fast_single_sample_1d_input(kernel, rng):
    robot = cura6(payload=1.0)
    q, qd, qdd = (x[0] for x in random_states(rng, 1))
    y = reg.torque_regressor(robot, q, qd, qdd)
    assert y.shape == (1, 6, 60)
    assert_exact(y[0], pin.computeJointTorqueRegressor(robot.model, robot.model.createData(), q, qd, qdd))


@pytest.mark.parametrize("n_samples", [1, 2000])
def test_fast_ur10e_urdf_equals_pinocchio(kernel, ur10e_urdf, rng, n_samples):
    robot = from_urdf(ur10e_urdf).with_payload(5.0)
    q, qd, qdd = random_states(rng, n_samples)
    fast = reg.torque_regressor(robot, q, qd, qdd)
    k = slice(0, 300)
    assert_exact(fast[k], pin_regressor(robot.model, q[k], qd[k], qdd[k]))
    assert_exact(fast, reg._torque_regressor_numpy(reg.chain_of(robot), q, qd, qdd))
    obs = reg.observation_matrix(robot, q, qd, qdd)
    assert_exact(obs, reg._observation_matrix_numpy(reg.chain_of(robot), q, qd, qdd))


def test_fast_general_axes_equal_pinocchio(kernel, rng):
    model = unaligned_arm(rng)
    q, qd, qdd = random_states(rng, 200, model.nv)
    assert_exact(reg.torque_regressor(model, q, qd, qdd), pin_regressor(model, q, qd, qdd))
    obs = reg.observation_matrix(model, q, qd, qdd)
    assert_exact(obs, reg._observation_matrix_numpy(reg.chain_of(model), q, qd, qdd))
    data = model.createData()
    theta = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    for k in range(3):  # each block row times the parameters is Pinocchio's joint wrench
        pin.rnea(model, data, q[k], qd[k], qdd[k])
        for i in range(model.nv):
            assert np.allclose(obs[k, 6 * i : 6 * i + 6] @ theta, data.f[i + 1].vector, atol=1e-9)


@pytest.mark.parametrize("n_samples", [1, 3000])
def test_fast_observation_matrix_equals_reference(kernel, rng, n_samples):
    robot = cura6(payload=2.0)
    q, qd, qdd = random_states(rng, n_samples)
    obs = reg.observation_matrix(robot, q, qd, qdd)
    assert_exact(obs, reg._observation_matrix_numpy(reg.chain_of(robot), q, qd, qdd))
    for i in range(6):
        assert np.all(obs[:, 6 * i : 6 * i + 6, : 10 * i] == 0)
    assert_exact(reg.project_on_axes(robot, obs), reg.torque_regressor(robot, q, qd, qdd))


@pytest.mark.parametrize("kinds", [("fv", "fc"), ("fc", "fv", "fo", "ia"), ("fo",)])
@pytest.mark.parametrize("eps", [0.0, 0.05])
def test_fast_friction_columns_appended(kernel, rng, kinds, eps):
    robot = cura6()
    q, qd, qdd = random_states(rng, 500)
    qd[:5] = 0.0  # sign(0) = tanh(0) = 0
    y = reg.torque_regressor(robot, q, qd, qdd, friction=kinds, coulomb_eps=eps)
    assert y.shape == (500, 6, 60 + 6 * len(kinds))
    assert_exact(y[:, :, :60], pin_regressor(robot.model, q, qd, qdd))
    assert np.array_equal(y[:, :, 60:], reg.friction_columns(qd, qdd, kinds, eps))


def test_numpy_fallback_when_disabled(kernel, rng, monkeypatch):
    robot = cura6(payload=1.5)
    q, qd, qdd = random_states(rng, 50)
    fast_y = reg.torque_regressor(robot, q, qd, qdd, friction=("fv", "fc"))
    fast_o = reg.observation_matrix(robot, q, qd, qdd)
    monkeypatch.setenv("TORQUEBENCH_NO_C", "1")
    assert _fast.kernel() is None
    assert_exact(reg.torque_regressor(robot, q, qd, qdd, friction=("fv", "fc")), fast_y)
    assert_exact(reg.observation_matrix(robot, q, qd, qdd), fast_o)


def test_no_compiler_falls_back_to_numpy(rng, monkeypatch, tmp_path):
    monkeypatch.delenv("TORQUEBENCH_NO_C", raising=False)
    monkeypatch.setenv("TORQUEBENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(_fast, "_compiler", lambda: None)
    monkeypatch.setattr(_fast, "_lib", None)
    monkeypatch.setattr(_fast, "_tried", False)
    monkeypatch.setattr(_fast, "_error", None)
    robot = cura6()
    q, qd, qdd = random_states(rng, 20)
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        y = reg.torque_regressor(robot, q, qd, qdd)
    assert "no C compiler" in (_fast.unavailable_reason() or "")
    assert_exact(y, pin_regressor(robot.model, q, qd, qdd))
    assert list(tmp_path.iterdir()) == []


def test_build_goes_to_cache_dir(kernel, monkeypatch, tmp_path):
    monkeypatch.setenv("TORQUEBENCH_CACHE", str(tmp_path / "cache"))
    assert _fast.cache_dir() == tmp_path / "cache"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lib = _fast._build()
    assert lib.tb_torque_regressor is not None
    built = [p.name for p in (tmp_path / "cache").iterdir()]
    assert len(built) == 1 and built[0].startswith("tb_regressor_")


@pytest.mark.parametrize("lanes", [1, 2, 8])
def test_kernel_lane_widths_agree(kernel, rng, monkeypatch, tmp_path, lanes):
    """The kernel built with another SIMD lane count (incl. a partial last group of samples) gives the same."""
    monkeypatch.setenv("TORQUEBENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(_fast, "CFLAGS", (*_fast.CFLAGS, f"-DTB_W={lanes}"))
    monkeypatch.setattr(_fast, "NATIVE_FLAGS", ())
    lib = _fast._build()
    robot = cura6(payload=1.0)
    chain = reg.chain_of(robot)
    q, qd, qdd = random_states(rng, 37)
    assert_exact(_fast.torque_regressor(lib, chain, q, qd, qdd), reg.torque_regressor(robot, q, qd, qdd))
    assert_exact(_fast.observation_matrix(lib, chain, q, qd, qdd), reg.observation_matrix(robot, q, qd, qdd))


def test_numpy_fallback_formulas_equal_pinocchio(rng, monkeypatch):
    """The no-compiler torque path (sample axis last, in blocks) on general axes, across block boundaries."""
    monkeypatch.setattr(reg, "_CHUNK", 7)
    model = unaligned_arm(rng, 6)
    chain = reg.chain_of(model)
    q, qd, qdd = random_states(rng, 50, model.nv)
    y = reg._torque_regressor_numpy_fast(chain, q, qd, qdd, extra_cols=3)
    assert y.shape == (50, 6, 63) and np.all(y[:, :, 60:] == 0)
    assert_exact(y[:, :, :60], pin_regressor(model, q, qd, qdd))
    assert_exact(y[:, :, :60], reg._torque_regressor_numpy(chain, q, qd, qdd))
