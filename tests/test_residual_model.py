"""The composition "a mean + any registered learner on its residual, shrunk on validation" (learners/residual.py):
it is its parts put together by hand, bit for bit, whatever the learner; it never loses to its mean on validation;
it saves and loads; a bad part is refused by name."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from learners.base import load
from learners.registry import make
from learners.residual import fit_shrinkage
from tests.test_learners_classical import trajectory, windows_of

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data():
    from identification.cura6 import cura6

    robot = cura6()
    q, qd, qdd, tau = trajectory(robot, 700, seed=3)
    tau = tau + 1.5 * np.tanh(qd / 0.05) + 0.3 * qd ** 3  # friction the rigid body without friction misses
    ws = windows_of(q, qd, qdd, tau, task="inverse_dynamics")
    cut = lambda a, b: replace(ws, x=ws.x[a:b], y=ws.y[a:b], k_next=ws.k_next[a:b],  # noqa: E731
                               moving=None if ws.moving is None else ws.moving[a:b], clip_id=None, tau_last=None)
    n = len(ws)
    return robot, cut(0, int(0.6 * n)), cut(int(0.6 * n), int(0.8 * n)), cut(int(0.8 * n), n)


@pytest.mark.parametrize("learner, options", [("arx", {}), ("delan", {"hidden": 16, "max_epochs": 3})])
def test_the_composition_is_its_parts_by_hand(data, learner, options):
    robot, train, val, test = data
    model = make("delan_residual", residual=learner, residual_options=options, friction="none", robot=robot,
                 max_samples=None, seed=4).fit(train, val)
    physics = make("rigid_body_ols", method="lmi", friction="none", robot=robot, max_samples=None, seed=4).fit(train)
    part = make(learner, **({**options, "seed": 4} if learner == "delan" else options))

    def res(ws):
        return replace(ws, y=ws.y - physics.predict(ws))

    part.fit(res(train), res(val))
    s = fit_shrinkage(val.y - physics.predict(val), part.predict(val))
    want = physics.predict(test) + s * part.predict(test)
    assert np.array_equal(model.predict(test), want)
    assert np.array_equal(model.shrink_, s)
    mean_mse = ((val.y - physics.predict(val)) ** 2).mean(axis=0)
    assert np.all(((val.y - model.predict(val)) ** 2).mean(axis=0) <= mean_mse + 1e-12)  # never worse on val


def test_network_record_save_load_and_refusals(data, tmp_path):
    robot, train, val, test = data
    model = make("delan_residual", residual_options={"hidden": 16}, max_epochs=2, robot=robot, friction="none",
                 max_samples=None).fit(train, val)
    assert len(model.training_["history"]) == 2 and model.training_["status"] == "not_converged"  # 2 epochs
    assert model.n_parameters_ == model.residual_.n_parameters_ > 0
    model.save(tmp_path / "m.pt")
    assert np.array_equal(load(tmp_path / "m.pt").predict(test), model.predict(test))
    with pytest.raises(ValueError, match="not a registered learner"):
        make("delan_residual", residual="nope", robot=robot).fit(train, val)
    with pytest.raises(ValueError, match="mean must be one of"):
        make("delan_residual", mean="median", robot=robot).fit(train, val)
    with pytest.raises(ValueError, match="has no option"):
        make("delan_residual", residual="arx", residual_options={"hidden": 3}, robot=robot).fit(train, val)
