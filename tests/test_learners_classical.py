"""Persistence, classical (identified physics) and hybrid predictors on constructed data; the registry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmark.data.windows import WindowSet
from learners.base import load
from learners.persistence import PersistencePredictor
from learners.registry import REGISTRY, TASKS_OF, make, names

torch.set_num_threads(1)
W = 4


@pytest.fixture(scope="module")
def robot():
    from identification.cura6 import cura6

    return cura6()


def trajectory(robot, n_samples: int = 300, seed: int = 0, bias: float = 0.0):
    """Smooth multi-sine joint trajectory; torque from the robot's own RNEA (+ a constant per-joint ``bias``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) / 24.0
    n = robot.n
    amp, w, ph = rng.uniform(0.3, 1.0, (3, n)), rng.uniform(0.5, 2.0, (3, n)), rng.uniform(0, 6, (3, n))
    q = (amp[:, None] * np.sin(w[:, None] * t[None, :, None] + ph[:, None])).sum(0)
    qd = (amp[:, None] * w[:, None] * np.cos(w[:, None] * t[None, :, None] + ph[:, None])).sum(0)
    qdd = -(amp[:, None] * w[:, None] ** 2 * np.sin(w[:, None] * t[None, :, None] + ph[:, None])).sum(0)
    tau = robot.rnea(q, qd, qdd) + bias * np.arange(1, n + 1)
    return q, qd, qdd, tau


def windows_of(q, qd, qdd, tau, task: str = "forecast", w: int = W) -> WindowSet:
    """Windows in the layout of learners.windows, built here: forecast rows t-W+1..t, target t+1; planned
    forecast rows hold kinematics one step ahead of the torque."""
    k = np.concatenate([q, qd, qdd], axis=1)
    n_t = q.shape[0]
    if task in ("forecast", "forecast_planned"):
        full = np.concatenate([k, tau], axis=1) if task == "forecast" else np.concatenate([k[1:], tau[:-1]], 1)
        x = np.stack([full[s:s + w] for s in range(n_t - w)])
        return WindowSet(x=x, y=tau[w:], k_next=k[w:], task=task, tau_last=tau[w - 1:-1].copy())
    x = np.stack([k[s + 1:s + 1 + w] for s in range(n_t - w)])
    return WindowSet(x=x, y=tau[w:], k_next=k[w:], task=task)


def test_persistence_is_last_torque(robot) -> None:
    ws = windows_of(*trajectory(robot, 60))
    p = PersistencePredictor().fit(ws)
    pred = p.predict(ws)
    assert np.array_equal(pred, ws.x[:, -1, 18:])  # tau(t) is the last row's torque columns
    assert not np.allclose(pred, ws.y)
    with pytest.raises(ValueError, match="forecast"):
        PersistencePredictor().fit(windows_of(*trajectory(robot, 60), task="inverse_dynamics"))


@pytest.mark.parametrize("task", ["forecast_planned", "inverse_dynamics"])
@pytest.mark.parametrize("friction", ["none", "viscous_coulomb"])
def test_ols_rigid_body_is_exact_on_rnea_torque(robot, task: str, friction: str) -> None:
    train = windows_of(*trajectory(robot, 300, seed=1), task=task)
    test = windows_of(*trajectory(robot, 80, seed=2), task=task)
    p = make("rigid_body_ols", friction=friction, robot=robot).fit(train)
    scale = np.abs(test.y).max()
    assert np.abs(p.predict(test) - test.y).max() < 1e-8 * scale
    assert p.predict(test).shape == test.y.shape


def test_causal_forecast_classical_sees_nothing_after_t(robot) -> None:
    """Strictly causal forecast: the model extrapolates 2 cls(t) - cls(t-1); the t+1 kinematics are not read."""
    train = windows_of(*trajectory(robot, 300, seed=1))
    test = windows_of(*trajectory(robot, 80, seed=2))
    for name in ("rigid_body_ols", "classical_persistence"):
        p = make(name, friction="none", robot=robot, method="ols").fit(train)
        a = p.predict(test)
        scrambled = WindowSet(x=test.x, y=test.y * 0, k_next=np.random.default_rng(0).normal(size=test.k_next.shape),
                              task="forecast", tau_last=test.tau_last)
        assert np.array_equal(p.predict(scrambled), a)
    cls = make("rigid_body_ols", friction="none", robot=robot).fit(train)
    at = lambda r: robot.rnea(*np.split(test.x[:, r, :18], 3, 1))  # noqa: E731
    assert np.allclose(cls.predict(test), 2 * at(-1) - at(-2), atol=1e-6)
    err = np.abs(cls.predict(test) - test.y).mean()
    assert 0 < err < 0.2 * np.abs(test.y).mean()  # a one-step extrapolation: close, not exact


def test_lmi_and_cubic_fit_rnea_torque_closely(robot) -> None:
    train = windows_of(*trajectory(robot, 300, seed=1), task="forecast_planned")
    test = windows_of(*trajectory(robot, 80, seed=2), task="forecast_planned")
    rms = np.sqrt(np.mean(test.y ** 2))
    for name in ("rigid_body_lmi", "cubic_friction"):
        err = make(name, robot=robot).fit(train).predict(test) - test.y
        assert np.sqrt(np.mean(err ** 2)) < 1e-3 * rms  # the prior regulariser leaves a small bias only


def test_classical_persistence_cancels_a_persistent_model_error(robot) -> None:
    clean = windows_of(*trajectory(robot, 300, seed=1), task="forecast_planned")
    biased = windows_of(*trajectory(robot, 80, seed=2, bias=0.7), task="forecast_planned")  # unmodelled torque
    cls = make("rigid_body_ols", friction="none", robot=robot).fit(clean)
    cp = make("classical_persistence", method="ols", friction="none", robot=robot).fit(clean)
    bias = 0.7 * np.arange(1, 7)
    assert np.allclose(cls.predict(biased) - biased.y, -bias, atol=1e-8)  # classical misses the bias
    assert np.abs(cp.predict(biased) - biased.y).max() < 1e-8 * np.abs(biased.y).max()  # ...this cancels it
    expected = biased.tau_last + cls.predict(biased) - cls.model_.predict(*np.split(biased.x[:, -2, :18], 3, 1))
    assert np.allclose(cp.predict(biased), expected)
    with pytest.raises(ValueError, match="forecast"):
        make("classical_persistence").fit(windows_of(*trajectory(robot, 60), task="inverse_dynamics"))


def test_hybrid_learns_the_physics_residual(robot, tmp_path) -> None:
    rng = np.random.default_rng(5)
    q, qd, qdd, tau = trajectory(robot, 300, seed=1)
    ws = windows_of(q, qd, qdd, tau + 0.05 * rng.normal(size=tau.shape), task="forecast_planned")
    h = make("hybrid", method="ols", friction="none", robot=robot, conv_channels=8, channels=8, max_epochs=3,
             progress=False, n_threads=1).fit(ws)
    cls = make("rigid_body_ols", friction="none", robot=robot).fit(ws)
    assert np.allclose(h.physics_.predict(ws), cls.predict(ws))
    # the network's target is the residual: its scale is the noise (0.05 Nm), not the torque (tens of Nm)
    assert np.all(h.residual_.y_scaler_.std < 0.2)
    err = np.abs(h.predict(ws) - ws.y).mean()
    assert err < 0.5 and err < 0.02 * np.abs(ws.y).mean()
    h.save(tmp_path / "h.pt")
    assert np.array_equal(load(tmp_path / "h.pt").predict(ws), h.predict(ws))
    inc = make("hybrid_inc", method="ols", friction="none", robot=robot, conv_channels=8, channels=8,
               max_epochs=3, progress=False, n_threads=1).fit(ws)
    z = inc.residual_.predict_standardised(ws)
    base = ws.tau_last + inc.physics_.cls_rows(ws)[0] - inc.physics_.cls_rows(ws)[1]
    assert np.allclose(inc.predict(ws), inc.shrink_ * inc.residual_.y_scaler_.inverse(z) + base)
    assert np.all((inc.shrink_ >= 0) & (inc.shrink_ <= 1))


def test_hybrid_is_its_parts_composed_bit_for_bit(robot) -> None:
    """The hybrid is a classical model plus a CNN-TCN fitted on that model's residual, nothing else: the same parts
    fitted by hand give the same predictions to the bit (an independent oracle of the composition)."""
    from dataclasses import replace

    from learners.residual import fit_shrinkage

    rng = np.random.default_rng(7)
    q, qd, qdd, tau = trajectory(robot, 300, seed=2)
    ws = windows_of(q, qd, qdd, tau + 0.05 * rng.normal(size=tau.shape), task="forecast_planned")
    train, val = replace(ws, x=ws.x[:200], y=ws.y[:200], k_next=ws.k_next[:200], tau_last=ws.tau_last[:200]), \
        replace(ws, x=ws.x[200:], y=ws.y[200:], k_next=ws.k_next[200:], tau_last=ws.tau_last[200:])
    opts = dict(conv_channels=8, channels=8, max_epochs=3, progress=False, n_threads=1, seed=3)
    for name, physics in (("hybrid", "rigid_body_ols"), ("hybrid_inc", "classical_persistence")):
        h = make(name, method="ols", friction="none", robot=robot, **opts).fit(train, val)
        cls = make(physics, method="ols", friction="none", robot=robot, seed=3).fit(train)
        def resid(w, cls=cls):
            return replace(w, y=np.asarray(w.y, dtype=np.float64) - cls.predict(w))

        net = make("cnn_tcn", **opts).fit(resid(train), resid(val))
        learned = net.y_scaler_.inverse(net.predict_standardised(val))
        s = fit_shrinkage(np.asarray(val.y, dtype=np.float64) - cls.predict(val), learned)
        assert np.array_equal(h.shrink_, s), name
        expected = cls.predict(ws) + s * net.y_scaler_.inverse(net.predict_standardised(ws))
        assert np.array_equal(h.predict(ws), expected), name


def test_classical_save_load_round_trip(robot, tmp_path) -> None:
    ws = windows_of(*trajectory(robot, 200, seed=3))
    p = make("rigid_body_ols", robot=robot).fit(ws)
    p.save(tmp_path / "c.pt")
    q = load(tmp_path / "c.pt")
    assert np.array_equal(q.predict(ws), p.predict(ws))
    assert q.get_params()["method"] == "ols"
    with pytest.raises(ValueError, match="fitted on task 'forecast'"):
        q.predict(windows_of(*trajectory(robot, 60), task="inverse_dynamics"))


def test_registry() -> None:
    with pytest.raises(ValueError, match="unknown predictor 'cnn-tcn'; valid names: persistence, .*cnn_tcn"):
        make("cnn-tcn")
    with pytest.raises(ValueError, match="no parameter"):
        make("tcn", chanels=8)
    for name in REGISTRY:
        p = make(name)
        assert p.name == name and not p.is_fitted
        if name.endswith("_inc"):
            assert p.target == "increment" and TASKS_OF[name] == ("forecast", "forecast_planned")
    assert "persistence" not in names("inverse_dynamics") and "cnn_tcn" in names("inverse_dynamics")
    assert {"persistence", "rigid_body_ols", "rigid_body_lmi", "cubic_friction", "classical_persistence",
            "mc_lstm", "cnn_lstm", "tcn", "cnn_tcn", "cnn_tcn_opt", "hybrid", "cnn_tcn_inc"} <= set(REGISTRY)
    assert make("cnn_tcn", max_epochs=3).get_params()["training"].max_epochs == 3
