"""One contract over the whole predictor registry (in the spirit of scikit-learn's estimator checks): keyword-only
constructors that only store hyperparameters, get/set/clone, fit returns self with learned state ending in ``_``,
predict validates its input and returns (B, n) finite torques, for every name and every task it supports."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmark.data.twin import make_twin, small_config
from benchmark.data.windows import make_windows
from learners.registry import REGISTRY, TASKS_OF, make

torch.set_num_threads(1)
FAST = {"max_epochs": 2, "lr": 3e-3, "progress": False, "n_threads": 1, "epoch_windows": 256}


@pytest.fixture(scope="module")
def data():
    from identification.robot import cura6

    clips = make_twin(small_config(n_train=2, n_test=2, train_samples=300, test_samples=(120, 140)))
    train = [c for c in clips if c.meta.role == "train"]
    test = [c for c in clips if c.meta.role == "test"]
    out = {}
    for task in TASKS_OF["arx"]:
        out[task] = (make_windows(train[:1], 6, task), make_windows(train[1:], 6, task), make_windows(test, 6, task))
    return out, cura6()


def _opts(name: str, robot) -> dict:
    valid = set(REGISTRY[name][0]._param_names())
    opts = {k: v for k, v in FAST.items() if k in valid}
    if "robot" in valid:
        opts["robot"] = robot
    if "max_samples" in valid:
        opts["max_samples"] = 2000
    return opts


CASES = [(name, task) for name in REGISTRY for task in TASKS_OF[name]]


@pytest.mark.parametrize("name,task", CASES, ids=[f"{n}-{t}" for n, t in CASES])
def test_predictor_contract(data, name: str, task: str) -> None:
    windows, robot = data
    train, val, test = windows[task]
    cls = REGISTRY[name][0]
    with pytest.raises(TypeError):  # keyword-only hyperparameters
        cls(1)
    p = make(name, **_opts(name, robot))
    params = p.get_params()
    assert set(params) == set(cls._param_names())
    assert not any(k.endswith("_") for k in vars(p) if not k.startswith("_")), "__init__ stores no learned state"
    c = p.clone()
    assert type(c) is type(p) and c.name == name and c.get_params().keys() == params.keys() and not c.is_fitted
    with pytest.raises(ValueError, match="not fitted"):
        p.predict(test)
    assert p.fit(train, val) is p and p.is_fitted
    learned = [k for k in vars(p) if k.endswith("_") and not k.startswith("_")]
    assert "task_" in learned and "n_joints_" in learned
    pred = p.predict(test)
    assert pred.shape == test.y.shape and np.all(np.isfinite(pred))
    assert not p.clone().is_fitted  # a clone never carries learned state
    other = next(t for t in ("inverse_dynamics", "forecast") if t != task)
    with pytest.raises(ValueError):
        p.predict(windows[other][2])
    with pytest.raises(ValueError, match="unknown parameter"):
        p.set_params(no_such_parameter=1)
