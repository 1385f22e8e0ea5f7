"""Predictors by name: ``make("cnn_tcn", max_epochs=5)``.

Every forecast network (and ARX) has an ``*_inc`` twin trained on the increment ``tau(t+1) - tau(t)`` (forecast
tasks only).
``TASKS_OF[name]`` lists the tasks a name supports.

Options of a name (:func:`option_names`) are its class's constructor parameters and, for a network
(``is_network`` tag), the fields of :class:`learners.training.Training` given flat: :func:`make` folds those into
the ``training`` parameter (:func:`learners.training.split_options`, the one mapping from flat settings to it).
"""

from __future__ import annotations

from typing import Any

from learners.arx import ARXPredictor
from learners.base import Predictor
from learners.delan import DelanPredictor
from learners.io import use_registry
from learners.kernel import KernelPredictor
from learners.lstm import LSTMPredictor, McLSTMPredictor
from learners.persistence import PersistencePredictor
from learners.physics import ClassicalPersistencePredictor, ClassicalPredictor
from learners.residual import NetworkResidualModel, ResidualModel
from learners.tcn import JOINTWISE_OPTIONS, CNNTCNPredictor, JointwiseCNNTCNPredictor
from learners.training import Training, split_options
from learners.windows import FORECAST_TASKS, TASKS

ALL = TASKS
FORECASTS = FORECAST_TASKS

#: name -> (class, default keyword arguments, tasks, one-line description)
REGISTRY: dict[str, tuple[type[Predictor], dict[str, Any], tuple[str, ...], str]] = {
    "persistence": (PersistencePredictor, {}, FORECASTS, "tau(t+1) = tau(t)"),
    "rigid_body_ols": (ClassicalPredictor, {"method": "ols", "friction": "viscous_coulomb"}, ALL,
                       "identified rigid body (OLS, base parameters) + viscous/Coulomb friction"),
    "rigid_body_lmi": (ClassicalPredictor, {"method": "lmi", "friction": "viscous_coulomb"}, ALL,
                       "identified rigid body (LMI, physically consistent) + viscous/Coulomb friction"),
    "cubic_friction": (ClassicalPredictor, {"method": "lmi", "friction": "cubic"}, ALL,
                       "identified rigid body (LMI) + cubic friction (paper ref. [11])"),
    "classical_persistence": (ClassicalPersistencePredictor, {"method": "lmi", "friction": "viscous_coulomb"},
                              FORECASTS, "tau(t) + cls(t+1) - cls(t), cls = rigid_body_lmi"),
    "arx": (ARXPredictor, {}, ALL, "linear ARX: ridge on the standardised window (alpha chosen on validation)"),
    "lstm": (LSTMPredictor, {}, ALL, "2 x 64 LSTM"),
    "mc_lstm": (McLSTMPredictor, {}, ALL, "multi-channel LSTM after ref. [14]"),
    "mc_lstm_trig": (McLSTMPredictor, {"inputs": "auto", "linear_skip": "auto"}, ALL,
                     "Mc-LSTM; inverse dynamics: each joint's LSTM also fed sin q, cos q, no linear skip path "
                     "(forecast: as mc_lstm)"),
    "cnn_lstm": (LSTMPredictor, {"conv_channels": 64, "layers": 1}, ALL, "CNN-LSTM after ref. [14]"),
    "tcn": (CNNTCNPredictor, {"conv_channels": None}, ALL, "TCN, kernel 3, dilations 1,2,4,8"),
    "cnn_tcn": (CNNTCNPredictor, {}, ALL, "CNN-TCN (paper Fig. 4)"),
    "cnn_tcn_paper": (CNNTCNPredictor, {"inputs": "raw", "linear_skip": False}, ALL,
                      "CNN-TCN, the bare paper architecture: the window as it is, no linear skip path"),
    "cnn_tcn_trig": (CNNTCNPredictor, {"inputs": "auto", "linear_skip": "auto"}, ALL,
                     "CNN-TCN; inverse dynamics: sin q, cos q of every step as inputs and no linear skip path "
                     "(forecast: as cnn_tcn)"),
    "cnn_tcn_opt": (JointwiseCNNTCNPredictor, JOINTWISE_OPTIONS, ALL,
                    "CNN-TCN, optimised input (paper Sec. V.B, Table II)"),
    "cnn_tcn_rf": (CNNTCNPredictor, {"conv_kernel": 2, "kernel_size": 2, "dilations": (1, 2, 4)}, ALL,
                   "CNN-TCN with its receptive field fitted to a 16-step window (kernels 2, dilations 1,2,4: "
                   "16 steps; the paper's sees 63): trains in sequence mode"),
    "hybrid": (NetworkResidualModel, {"residual": "cnn_tcn", "target": "absolute", "friction": "viscous_coulomb"},
               ALL, "rigid_body_lmi + CNN-TCN on its residual, shrunk on validation"),
    "gp_residual": (ResidualModel, {"residual": "sgpr", "residual_options": {"features": "physics"}}, ALL,
                    "cubic_friction + sparse GP (SGPR, ARD RBF) on its residual, shrunk on validation; forecast: "
                    "classical_persistence + GP"),
    "rff_residual": (ResidualModel, {"residual": "rff", "residual_options": {"features": "physics"}}, ALL,
                     "cubic_friction + random-Fourier-features ridge on its residual, shrunk on validation"),
    "gp": (ResidualModel, {"mean": "none", "residual": "sgpr"}, ALL,
           "sparse GP (SGPR, ARD RBF) on the torque (forecast: on the increment over persistence)"),
    "delan": (DelanPredictor, {}, ("inverse_dynamics",),
              "Deep Lagrangian Network (Lutter et al. 2019): M(q)=LL^T+eps I, learned potential, Coriolis by "
              "autodiff, dissipative viscous+Coulomb friction head; no URDF"),
    "delan_nofriction": (DelanPredictor, {"friction": False}, ("inverse_dynamics",),
                         "DeLaN as the paper: no friction head"),
    "delan_residual": (NetworkResidualModel, {"residual": "delan"}, ALL,
                       "cubic_friction + DeLaN on its residual, shrunk on validation (forecast tasks: "
                       "classical_persistence + DeLaN on the state of the window's last row)"),
}
for _base in ("arx", "lstm", "mc_lstm", "cnn_lstm", "tcn", "cnn_tcn", "cnn_tcn_opt", "cnn_tcn_rf", "hybrid"):
    _cls, _kw, _tasks, _desc = REGISTRY[_base]
    _d = _desc + (", increment target" if _base != "hybrid" else ", residual of classical_persistence")
    REGISTRY[f"{_base}_inc"] = (_cls, {**_kw, "target": "increment"}, FORECASTS, _d)

#: learners that are parts of a composition only (the kernel models of ``gp_residual``, ``rff_residual``, ``gp``):
#: built by name like a predictor (:class:`learners.residual.ResidualModel` ``residual``), never a benchmark row
PARTS: dict[str, tuple[type[Predictor], dict[str, Any], tuple[str, ...], str]] = {
    "sgpr": (KernelPredictor, {"kernel": "gp"}, ALL,
             "sparse GP (SGPR, ARD RBF) on the target from the window's last state, no mean, no shrinkage"),
    "rff": (KernelPredictor, {"kernel": "rff"}, ALL,
            "random-Fourier-features ridge on the target from the window's last state, no mean, no shrinkage"),
}

TASKS_OF: dict[str, tuple[str, ...]] = {k: v[2] for k, v in REGISTRY.items()}
use_registry({**REGISTRY, **PARTS})  # the allow-list of the safe file format (learners.io never imports this module)


def family(name: str) -> str:
    """The comparison family of a registered name: its class's ``family`` tag (:data:`learners.base.FAMILIES`)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; valid names: {', '.join(REGISTRY)}")
    return REGISTRY[name][0].family


def names(task: str | None = None) -> list[str]:
    """Registered names (those supporting ``task`` if given)."""
    return [k for k, v in REGISTRY.items() if task is None or task in v[2]]


def describe() -> str:
    return "\n".join(f"{k:24s} {v[3]}  [{', '.join(v[2])}]" for k, v in REGISTRY.items())


def _own_options(cls: type[Predictor]) -> list[str]:
    """A class's parameters, plus the :class:`Training` fields for a network (``training`` itself included)."""
    return cls._param_names() + (list(Training.field_names()) if cls.is_network else [])


def _routed_options(name: str, residual: str | None = None) -> list[str]:
    """The options a composition (``routes_options`` tag) passes on to its residual learner: the learner's options
    (``residual``, else the entry's) that the composition does not have itself."""
    cls, kw, _, _ = REGISTRY[name]
    if not getattr(cls, "routes_options", False):
        return []
    residual = residual or kw["residual"]
    learners = {**REGISTRY, **PARTS}
    if residual not in learners:
        raise ValueError(f"predictor {name!r}: residual {residual!r} is not a registered learner; valid: "
                         f"{', '.join(learners)}")
    own = set(_own_options(cls))
    inner = _own_options(learners[residual][0]) + (_routed_options(residual) if residual in REGISTRY else [])
    return [k for k in inner if k not in own]


def option_names(name: str) -> list[str]:
    """What :func:`make` accepts for ``name``: the class's parameters, the :class:`Training` fields for a network
    (``training`` itself included), and for a composition its residual learner's options (:func:`make`)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; valid names: {', '.join(REGISTRY)}")
    return _own_options(REGISTRY[name][0]) + _routed_options(name)


def make(name: str, **overrides: Any) -> Predictor:
    """A new, unfitted predictor ``name`` with its defaults updated by ``overrides`` (unknown arguments of the
    class are rejected). For a network, :class:`Training` fields may be given flat (``max_epochs=5``): they
    update ``training`` (the one given, else the registry default, else ``Training()``). For a composition
    (:class:`learners.residual.ResidualModel`) an option of its residual learner that it does not have itself goes
    to ``residual_options`` (over the entry's; an explicit ``residual_options`` key wins)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; valid names: {', '.join(REGISTRY)}")
    cls, kw, _, _ = REGISTRY[name]
    routed = set(_routed_options(name, overrides.get("residual")))
    valid = set(_own_options(cls)) | routed
    bad = sorted(set(overrides) - valid)
    if bad:
        raise ValueError(f"predictor {name!r} ({cls.__name__}) has no parameter(s) {bad}; valid: {sorted(valid)}")
    params = {**kw, **{k: v for k, v in overrides.items() if k not in routed}}
    if routed & set(overrides):
        params["residual_options"] = {**(kw.get("residual_options") or {}),
                                      **{k: overrides[k] for k in routed & set(overrides)},
                                      **(overrides.get("residual_options") or {})}
    if cls.is_network:
        params, training = split_options(params, kw.get("training"))
        params["training"] = training
    obj = cls(**params)
    obj.name = name
    return obj
