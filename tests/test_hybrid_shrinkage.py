"""A hybrid never loses to its physics: the residual is shrunk per joint on validation where it does not help.

The shift: in the training regime the measured torque holds an extra friction-like torque on every joint; in the
validation / test regime it is gone on joints 1-3 and still there on joints 4-6 (say, a drive serviced between the
recordings). A residual learned and validated on the training regime (``fit(train)``: the last block of the
training windows validates, unshrunk) then hurts joints 1-3 of the test regime; validated and shrunk on windows of
the new regime (``fit(train, val)``) it is switched off there and kept where it still helps.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.registry import make
from learners.residual import fit_shrinkage
from tests.test_learners_classical import trajectory, windows_of

torch.set_num_threads(1)
SHIFTED = np.array([True, True, True, False, False, False])  # joints whose residual is gone after the shift


def test_fit_shrinkage_known_answers() -> None:
    rng = np.random.default_rng(0)
    r = rng.normal(size=(200, 4))
    other = rng.normal(size=200)
    other -= (other @ r[:, 3]) / (r[:, 3] @ r[:, 3]) * r[:, 3]  # orthogonal to r[:, 3]
    g = np.stack([2.0 * r[:, 0], -r[:, 1], 0.5 * r[:, 2], other], axis=1)
    assert np.allclose(fit_shrinkage(r, g), [0.5, 0.0, 1.0, 0.0])  # halve / drop / never amplify / unrelated
    assert np.array_equal(fit_shrinkage(r, np.zeros_like(r)), np.zeros(4))
    with pytest.raises(ValueError, match="same"):
        fit_shrinkage(r, g[:, :3])


@pytest.fixture(scope="module")
def robot():
    from identification.cura6 import cura6

    return cura6()


def _subset(ws, idx):
    return type(ws)(x=ws.x[idx], y=ws.y[idx], k_next=ws.k_next[idx], task=ws.task)


@pytest.fixture(scope="module")
def shift(robot):
    """One trajectory; its windows drawn at random into train / validation / test; the torque of the training
    windows holds the extra torque on every joint, that of validation and test on the unshifted joints only."""
    q, qd, qdd, tau = trajectory(robot, 800, seed=1)
    extra = 2.0 * np.tanh(qd / 0.1) + 0.5 * qd
    noise = 0.02 * np.random.default_rng(7).standard_normal(tau.shape)
    before = windows_of(q, qd, qdd, tau + extra + noise, task="inverse_dynamics")
    after = windows_of(q, qd, qdd, tau + extra * ~SHIFTED + noise, task="inverse_dynamics")
    perm = np.random.default_rng(0).permutation(len(before))
    train, val, test = _subset(before, perm[:450]), _subset(after, perm[450:600]), _subset(after, perm[600:])
    physics = make("rigid_body_ols", friction="none", robot=robot).fit(train)
    return train, val, test, physics


def _mae(p, ws) -> np.ndarray:
    return np.abs(p.predict(ws) - ws.y).mean(axis=0)


def _check(shrunk, unshrunk, physics, test) -> None:
    e_phys, e_raw, e_shrunk = _mae(physics, test), _mae(unshrunk, test), _mae(shrunk, test)
    assert np.all(e_raw[SHIFTED] > 1.5 * e_phys[SHIFTED])  # the unshrunk residual hurts where the regime shifted
    assert np.all(e_shrunk <= e_phys * 1.02 + 1e-3)  # shrunk: no joint worse than the physics part
    assert e_shrunk.sum() < e_phys.sum()  # ... and it still helps where the residual persists
    used = np.abs(shrunk.predict(test) - physics.predict(test)).mean(axis=0)  # the residual it adds [Nm]
    learned = np.abs(unshrunk.predict(test) - physics.predict(test)).mean(axis=0)
    assert np.all(used[SHIFTED] < 0.25 * learned[SHIFTED])  # (almost) switched off where the regime shifted
    assert np.all(shrunk.shrink_[~SHIFTED] > 0.7)  # kept where it helps
    assert np.array_equal(unshrunk.shrink_, np.ones(6))


@pytest.mark.parametrize("name", ["rff_residual", "gp_residual"])
def test_kernel_residual_shrinks_where_it_hurts(robot, shift, name: str) -> None:
    train, val, test, physics = shift
    opts = dict(robot=robot, method="ols", friction="none", n_features=300, n_inducing=32, hyper_samples=500,
                iterations=40)
    _check(make(name, **opts).fit(train, val), make(name, shrink=False, **opts).fit(train), physics, test)


def test_network_hybrid_shrinks_where_it_hurts(robot, shift) -> None:
    train, val, test, physics = shift
    opts = dict(robot=robot, method="ols", friction="none", conv_channels=8, channels=8, max_epochs=30, patience=30,
                progress=False, n_threads=1, lr=3e-3)
    _check(make("hybrid", **opts).fit(train, val), make("hybrid", shrink=False, **opts).fit(train), physics, test)
