"""The kernel learners (learners.kernel) and the compositions built on them (gp_residual, rff_residual, gp:
learners.residual)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.base import load
from learners.kernel import RandomFeatures, SparseGP, features
from learners.registry import make
from tests.test_learners_classical import trajectory, windows_of

torch.set_num_threads(1)
NOISE = 0.05


def _truth(x: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(2.0 * x[:, 0]) + 0.5 * x[:, 1] ** 2, np.cos(x[:, 1]) * x[:, 0]], axis=1)


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, (800, 3))  # the third input is irrelevant
    y = _truth(x) + NOISE * rng.standard_normal((800, 2))
    x_test = rng.uniform(-1.8, 1.8, (300, 3))
    return x, y, x_test


@pytest.fixture(scope="module")
def gp(synthetic):
    x, y, _ = synthetic
    return SparseGP(n_inducing=32, hyper_samples=800, iterations=100, lr=0.05, seed=0).fit(x, y)


def test_sparse_gp_recovers_a_synthetic_function(gp, synthetic) -> None:
    _, _, x_test = synthetic
    mean, std = gp.predict(x_test, return_std=True)
    rmse = np.sqrt(((mean - _truth(x_test)) ** 2).mean(axis=0))
    assert np.all(rmse < 1.5 * NOISE)  # the function, not the noise: error near (here below) the noise level
    assert np.allclose(gp.noise_ ** 0.5 * gp.y_std_, NOISE, rtol=0.4)  # the bound finds the noise
    assert np.all(gp.lengthscale_.argmax(axis=1) == 2)  # ARD: the irrelevant input has the longest length scale
    # predictive std: near the noise where data is, near the prior spread far from it
    assert np.all(np.median(std, axis=0) < 2.0 * NOISE)
    far = np.full((5, 3), 8.0)
    _, std_far = gp.predict(far, return_std=True)
    assert np.all(std_far > 10 * NOISE)
    assert np.allclose(std_far, np.sqrt(gp.outputscale_ + gp.noise_) * gp.y_std_, rtol=1e-3)


def test_random_features_ridge_fits_and_picks_on_validation(synthetic) -> None:
    x, y, x_test = synthetic
    rf = RandomFeatures(n_features=300, seed=0).fit(x[:600], y[:600], x[600:], y[600:])
    rmse = np.sqrt(((rf.predict(x_test) - _truth(x_test)) ** 2).mean(axis=0))
    assert np.all(rmse < 0.3 * _truth(x_test).std(axis=0))
    assert set(rf.bandwidth_) <= set(rf.bandwidths) and set(rf.alpha_) <= set(rf.alphas)
    with pytest.raises(ValueError, match="3 input features"):
        rf.predict(x_test[:, :2])


@pytest.fixture(scope="module")
def robot():
    from identification.cura6 import cura6

    return cura6()


def _residual(qd: np.ndarray, q: np.ndarray) -> np.ndarray:
    """An unmodelled torque [Nm] the rigid body cannot express: smooth friction + position ripple."""
    return 1.5 * np.tanh(qd / 0.1) + 0.5 * np.sin(2.0 * q)


def _data(robot, n: int, seed: int, task: str = "inverse_dynamics"):
    q, qd, qdd, tau = trajectory(robot, n, seed=seed)
    rng = np.random.default_rng(seed + 100)
    extra = _residual(qd, q)
    return windows_of(q, qd, qdd, tau + extra + NOISE * rng.standard_normal(tau.shape), task=task), extra


def _subset(ws, idx):
    return type(ws)(x=ws.x[idx], y=ws.y[idx], k_next=ws.k_next[idx], task=ws.task,
                    tau_last=None if ws.tau_last is None else ws.tau_last[idx])


def test_gp_residual_recovers_the_physics_residual(robot, tmp_path) -> None:
    ws, _ = _data(robot, 1100, 1)  # one trajectory, windows drawn at random into train / validation / test
    perm = np.random.default_rng(0).permutation(len(ws))
    train, val, test = _subset(ws, perm[:700]), _subset(ws, perm[700:850]), _subset(ws, perm[850:])
    opts = dict(robot=robot, method="ols", friction="none", n_inducing=48, hyper_samples=700, iterations=60)
    gp = make("gp_residual", **opts).fit(train, val)
    phys = make("rigid_body_ols", friction="none", robot=robot).fit(train)
    err_phys = np.abs(phys.predict(test) - test.y).mean(axis=0)
    err = np.abs(gp.predict(test) - test.y).mean(axis=0)
    assert np.all(err_phys > 0.3)  # the physics alone misses the residual ...
    assert np.all(err < 0.15 * err_phys) and np.all(err < 5 * NOISE)  # ... the GP on its residual recovers it
    assert np.all(gp.shrink_ > 0.8)  # it helps on validation, so it is kept
    std = gp.predict_std(test)
    assert std.shape == test.y.shape and np.all(std > 0)
    cover = (np.abs(gp.predict(test) - test.y) <= 1.96 * std).mean()
    assert 0.8 < cover <= 1.0  # calibrated on validation
    gp.save(tmp_path / "gp.pt")
    back = load(tmp_path / "gp.pt")
    assert np.allclose(back.predict(test), gp.predict(test)) and np.allclose(back.predict_std(test), std)
    with pytest.raises(ValueError, match="fitted on task 'inverse_dynamics'"):
        gp.predict(windows_of(*trajectory(robot, 60), task="forecast"))


def test_rff_residual_and_gp_without_mean(robot, tmp_path) -> None:
    (train, _), (val, _), (test, _) = (_data(robot, 700, 1), _data(robot, 200, 2), _data(robot, 200, 3))
    phys = make("rigid_body_ols", friction="none", robot=robot).fit(train)
    err_phys = np.abs(phys.predict(test) - test.y).mean()
    rff = make("rff_residual", robot=robot, method="ols", friction="none", n_features=300, features="state")
    rff.fit(train, val)
    assert np.abs(rff.predict(test) - test.y).mean() < 0.5 * err_phys
    assert rff.predict_std(test) is None  # no predictive std for the ridge
    rff.save(tmp_path / "rff.pt")
    assert np.allclose(load(tmp_path / "rff.pt").predict(test), rff.predict(test))
    bare = make("gp", n_inducing=32, hyper_samples=500, iterations=40).fit(train, val)
    assert not hasattr(bare, "physics_") and bare.predict(test).shape == test.y.shape


@pytest.mark.parametrize("task", ["forecast", "forecast_planned"])
def test_forecast_mean_and_features(robot, task: str) -> None:
    (train, _), (test, _) = _data(robot, 300, 1, task), _data(robot, 120, 3, task)
    n = train.n_joints
    f = features(test)
    assert f.shape == (len(test), 7 * n)
    assert np.array_equal(f[:, 5 * n:6 * n], test.tau_last)  # tau(t) is an input of the forecast residual
    assert features(test, "history").shape == (len(test), 9 * n)
    p = make("rff_residual", robot=robot, method="ols", friction="none", n_features=100).fit(train)
    cp = make("classical_persistence", method="ols", friction="none", robot=robot).fit(train)
    assert np.allclose(p.mean_prediction(test), cp.predict(test))  # the mean of a forecast is classical persistence
    bare = make("rff_residual", mean="none", features="state", n_features=100).fit(train)
    assert np.array_equal(bare.mean_prediction(test), test.tau_last)  # without physics: persistence
    phys = make("rff_residual", robot=robot, method="ols", friction="none", n_features=100, features="physics")
    assert phys.fit(train).predict(test).shape == test.y.shape
    view = phys._learner_view(test)  # what the kernel learner reads: the windows + the mean's torque at the last row
    assert np.array_equal(view.prior, phys.physics_.cls_rows(test)[0])
    assert phys.residual_._x(view).shape == (len(test), 11 * n)  # + cls and |cls| tanh(qd / 0.02)
    with pytest.raises(ValueError, match="mean='physics'"):
        make("rff_residual", mean="none", features="physics").fit(train)
