"""The predictor contract, checked property by property over every registry name (after scikit-learn's
``utils/estimator_checks.py``): each test below is one property, parametrised over the names, so a failure names
the property and the predictor.

Properties: the constructor is keyword-only and only stores its arguments (nothing else set in ``__init__``,
``clone`` works and refuses a constructor that alters a parameter); the class tags agree with the parameters;
``fit`` returns self, sets learned state ending in ``_`` and leaves the parameters alone; ``fit`` twice with one
seed gives the same predictions; ``fit`` scopes threads and torch's random state; a save/load round trip predicts
bit for bit the same; ``predict`` refuses an unfitted predictor, a wrong window shape and another task.

Each name is fitted on tiny data with a tiny budget (one task per name: inverse dynamics where it supports it,
else the forecast), once per module for the read-only checks.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from benchmark.data.twin import make_twin, small_config
from benchmark.data.windows import make_windows
from learners.base import FAMILIES, Predictor, load
from learners.registry import REGISTRY, TASKS_OF, family, make, option_names
from learners.training import Training
from learners.windows import WindowSet

W = 6
#: small, quick networks: a budget that learns something in a few epochs (a failed training is no result)
TINY = {"max_epochs": 2, "lr": 3e-3, "progress": False, "n_threads": 1, "epoch_windows": 256, "batch_size": 64,
        "channels": 8, "conv_channels": 8, "hidden": 8, "dense": 8, "max_samples": 2000,
        "n_inducing": 8, "hyper_samples": 200, "iterations": 3, "n_features": 32, "max_fit_samples": 2000}
#: a network without the skip path starts from nothing: the budget that lets it beat its untrained start
BARE = {"max_epochs": 4, "lr": 1e-2, "epoch_windows": None, "batch_size": 32}
NAMES = list(REGISTRY)


def task_of(name: str) -> str:
    return "inverse_dynamics" if "inverse_dynamics" in TASKS_OF[name] else TASKS_OF[name][0]


def bare(name: str) -> bool:
    """A network without the skip path on its task ("auto": none in inverse dynamics)."""
    skip = REGISTRY[name][1].get("linear_skip")
    return skip is False or (skip == "auto" and task_of(name) == "inverse_dynamics")


def fit_data(windows: dict, name: str) -> tuple:
    """(train, val, test) of the name's task; a bare network validates on its training clip (on a 300-sample clip
    it cannot beat its untrained start on another motion, which its training would rightly call a failure)."""
    train, val, test = windows[task_of(name)]
    return train, (train if bare(name) else val), test


@pytest.fixture(scope="module")
def data():
    from identification.cura6 import cura6

    clips = make_twin(small_config(n_train=2, n_test=2, train_samples=300, test_samples=(120, 140)))
    train = [c for c in clips if c.meta.role == "train"]
    test = [c for c in clips if c.meta.role == "test"]
    out = {task: (make_windows(train[:1], W, task), make_windows(train[1:], W, task), make_windows(test, W, task))
           for task in TASKS_OF["arx"]}
    return out, cura6()


def tiny_options(name: str) -> dict:
    """The small budget ``name``'s options accept (a part its registry entry switches off, ``None``, stays off)."""
    valid = set(option_names(name))
    budget = {**TINY, **BARE} if bare(name) else TINY
    return {k: v for k, v in budget.items() if k in valid and REGISTRY[name][1].get(k, 0) is not None}


def tiny(name: str, robot) -> Predictor:
    """``name`` with the small budget its options accept, and ``robot`` where the class needs one."""
    kw = tiny_options(name)
    if REGISTRY[name][0].needs_robot:
        kw["robot"] = robot
    return make(name, **kw)


@dataclasses.dataclass
class Fitted:
    predictor: Predictor
    returned: object  # what fit returned
    before: dict  # get_params() before fit
    copies: dict  # deep copies of those values (robot aside)
    pred: np.ndarray  # test predictions


@pytest.fixture(scope="module")
def fitted(data):
    """name -> :class:`Fitted`, one fit per name on its task (made on first use, shared by the checks)."""
    windows, robot = data
    cache: dict[str, Fitted] = {}

    def get(name: str) -> Fitted:
        if name not in cache:
            train, val, test = fit_data(windows, name)
            p = tiny(name, robot)
            before = p.get_params()
            copies = {k: copy.deepcopy(v) for k, v in before.items() if k != "robot"}
            returned = p.fit(train, val)
            cache[name] = Fitted(p, returned, before, copies, p.predict(test))
        return cache[name]

    return get


# --- construction ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_init_only_stores_its_arguments(data, name: str) -> None:
    windows, robot = data
    cls = REGISTRY[name][0]
    with pytest.raises(TypeError):  # keyword-only hyperparameters
        cls(1)
    names = cls._param_names()  # raises for *args / **kwargs
    p = tiny(name, robot)
    params = p.get_params()
    assert list(params) == names
    assert set(vars(p)) - {"name"} == set(names), "__init__ sets exactly its parameters, nothing else"
    defaults = {k: v.default for k, v in __import__("inspect").signature(cls.__init__).parameters.items()
                if k != "self"}
    given, applied = {**REGISTRY[name][1]}, tiny_options(name)
    for k in names:  # every argument stored as given (the same object): the test's, registry values, defaults
        if k in ("robot", "training"):
            continue
        if k == "residual_options" and getattr(cls, "routes_options", False):  # routed: the learner's options
            own = set(names) | set(Training.field_names())
            want = {**(given.get(k) or {}), **{a: v for a, v in applied.items() if a not in own}}
            assert params[k] == (want or None), k
        elif k in applied:
            assert params[k] == applied[k], k
        elif k in given:
            assert params[k] is given[k] or params[k] == given[k], k
        else:
            assert params[k] is defaults[k], f"{k}: stored {params[k]!r}, default {defaults[k]!r}"
    c = p.clone()  # refuses a constructor that alters a parameter
    assert type(c) is cls and c.name == name and not c.is_fitted
    assert c.get_params().keys() == params.keys()
    with pytest.raises(ValueError, match="unknown parameter"):
        p.set_params(no_such_parameter=1)
    with pytest.raises(ValueError, match="not fitted"):
        p.predict(windows[task_of(name)][2])


def test_clone_refuses_a_constructor_that_alters_a_parameter() -> None:
    base = REGISTRY["tcn"][0]

    class Tupling(base):
        def __init__(self, *, dilations=(1, 2)) -> None:
            self.dilations = list(dilations)  # a transformation: get_params no longer returns what was given

    with pytest.raises(RuntimeError, match="does not store parameter 'dilations'"):
        Tupling(dilations=(1, 2)).clone()

    class Kwargs(base):
        def __init__(self, **kwargs) -> None:
            self.kwargs = kwargs

    with pytest.raises(TypeError, match="must name every hyperparameter"):
        Kwargs().get_params()


@pytest.mark.parametrize("name", NAMES)
def test_tags_agree_with_the_parameters(name: str) -> None:
    cls, _, tasks, _ = REGISTRY[name]
    params = set(cls._param_names())
    assert cls.is_network <= ("training" in params)  # a composition passes ``training`` to a network part only
    assert cls.is_network or "training" not in params or getattr(cls, "routes_options", False)
    assert cls.needs_robot == ({"robot", "max_samples"} <= params)
    assert set(tasks) <= set(cls.tasks)
    assert set(cls.tags()) == {"tasks", "is_network", "needs_robot", "family"}
    assert cls.family in FAMILIES and cls.family != "other", f"{name}: class {cls.__name__} names no family"
    assert family(name) == cls.family


# --- fitting ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_fit_returns_self_and_leaves_parameters_alone(data, fitted, name: str) -> None:
    windows, _ = data
    f = fitted(name)
    p = f.predictor
    assert f.returned is p and p.is_fitted
    after = p.get_params()
    assert all(after[k] is f.before[k] for k in f.before), "fit replaced a parameter"
    assert all(after[k] == f.copies[k] for k in f.copies), "fit changed a parameter"
    learned = {k for k in vars(p) if k not in f.before and k != "name"}
    assert {"task_", "n_joints_"} <= learned and all(k.endswith("_") for k in learned)
    test = windows[task_of(name)][2]
    assert f.pred.shape == test.y.shape and np.all(np.isfinite(f.pred))
    assert not p.clone().is_fitted  # a clone never carries learned state


@pytest.mark.parametrize("name", NAMES)
def test_fit_twice_with_one_seed_gives_the_same_predictions(data, fitted, name: str) -> None:
    windows, _ = data
    f = fitted(name)
    train, val, test = fit_data(windows, name)
    torch.manual_seed(12345)  # the caller's random state must not matter
    np.random.seed(12345)
    again = f.predictor.clone().fit(train, val).predict(test)
    assert np.array_equal(again, f.pred)


@pytest.mark.parametrize("name", [n for n in NAMES if REGISTRY[n][0].is_network][:3])
def test_fit_scopes_threads_and_random_state(data, name: str) -> None:
    windows, robot = data
    train, val, _ = windows[task_of(name)]
    threads = torch.get_num_threads()
    torch.manual_seed(7)
    expected = torch.rand(3)
    torch.manual_seed(7)
    tiny(name, robot).set_params(training=Training(max_epochs=1, progress=False, n_threads=threads + 1)).fit(train,
                                                                                                             val)
    assert torch.get_num_threads() == threads
    assert torch.equal(torch.rand(3), expected), "fit consumed or reseeded the caller's random stream"


# --- persistence -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_save_load_round_trip(data, fitted, name: str, tmp_path) -> None:
    windows, _ = data
    p, pred = fitted(name).predictor, fitted(name).pred
    p.save(tmp_path / "p.pt")
    q = load(tmp_path / "p.pt")
    assert type(q) is type(p) and q.name == name
    assert q.get_params().keys() == p.get_params().keys()
    assert all(q.get_params()[k] == v for k, v in p.get_params().items() if k != "robot")
    assert np.array_equal(q.predict(windows[task_of(name)][2]), pred)


# --- predict validates -----------------------------------------------------------------------------------------
def _with(ws: WindowSet, **changes) -> WindowSet:
    return dataclasses.replace(ws, **changes)


@pytest.mark.parametrize("name", NAMES)
def test_predict_rejects_a_wrong_window_shape(data, fitted, name: str) -> None:
    windows, _ = data
    p = fitted(name).predictor
    test = windows[task_of(name)][2]
    if hasattr(p, "window_"):  # a predictor that reads the whole window was fitted on one length
        longer = np.concatenate([test.x[:, :1], test.x], axis=1)  # one step more than fitted
        with pytest.raises(ValueError, match="W=6"):
            p.predict(_with(test, x=longer))
    with pytest.raises(ValueError, match="expects x of shape"):
        p.predict(_with(test, x=test.x[:, :, :-1]))
    with pytest.raises(ValueError, match="expected x of shape"):
        p.predict(_with(test, x=test.x[:, 0]))
    other = "forecast" if task_of(name) == "inverse_dynamics" else "inverse_dynamics"
    with pytest.raises(ValueError):
        p.predict(windows[other][2])
