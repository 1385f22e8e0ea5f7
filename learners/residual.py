"""A mean + a learned residual, shrunk on validation: one composition whose residual learner is any registered one.

:class:`ResidualModel` is ``tau(t+1) = mean(window) + s * g(window)``, a meta-estimator in scikit-learn's sense
(``TransformedTargetRegressor``): it takes its residual learner as a parameter (``residual``, a registry name, with
``residual_options``), fits it on the training windows with the mean's residual ``y - mean`` as their target, and
scales it per joint by ``s`` in [0, 1] on the validation windows (:func:`learners.physics.fit_shrinkage`), so on
validation it never loses to its mean.

* ``mean="physics"``: the identified rigid body + friction of :class:`learners.physics.ClassicalPredictor`
  (``method``, ``friction``; identified on the training windows only): ``cls(t+1)`` in inverse dynamics, classical +
  residual persistence ``tau(t) + cls(last) - cls(prev)`` in the forecast tasks. ``mean="none"``: 0 (inverse
  dynamics) or ``tau(t)`` (persistence, forecast tasks).
* ``residual``: a registered learner (e.g. ``"delan"``: a Lagrangian network of the residual -- its mass matrix,
  potential and dissipative friction then describe what the identified model misses). A network learner gets this
  predictor's ``seed`` and ``training``; its learning curve is this predictor's.

Every part sees only the window (the information set of the task); the learner is fitted on the training windows
and shrunk on the validation windows, never on test data.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from learners import io
from learners.base import Predictor
from learners.physics import ClassicalPredictor, _tail, fit_shrinkage, physics_of
from learners.trainer import DEFAULT_TRAINING
from learners.training import Training
from learners.windows import WindowSet, is_forecast

MEANS = ("physics", "none")


class ResidualModel(Predictor):
    """Mean + a registered residual learner, shrunk per joint on validation (module docstring).

    ``mean``: ``"physics" | "none"``; ``residual``: a registry name; ``residual_options``: its options (JSON);
    physics options as :class:`learners.physics.ClassicalPredictor` (``method``, ``friction``, ``robot``,
    ``identify_kwargs``, ``max_samples``); ``seed`` and ``training``: given to a network learner (and the seed to
    the identification subset); ``shrink=False``: ``s = 1``."""

    is_network = True
    needs_robot = True
    family = "semi_parametric"

    def __init__(self, *, mean: str = "physics", residual: str = "delan", residual_options: dict | None = None,
                 method: str = "lmi", friction: str = "cubic", robot=None, identify_kwargs: dict | None = None,
                 max_samples: int | None = None, seed: int = 0, training: Training = DEFAULT_TRAINING,
                 shrink: bool = True) -> None:
        self.mean = mean
        self.residual = residual
        self.residual_options = residual_options
        self.method = method
        self.friction = friction
        self.robot = robot
        self.identify_kwargs = identify_kwargs
        self.max_samples = max_samples
        self.seed = seed
        self.training = training
        self.shrink = shrink

    # --- parts ---------------------------------------------------------------------------------------------------
    def _physics(self) -> ClassicalPredictor:
        return physics_of(self)

    def _learner(self) -> Predictor:
        """The residual learner, built as :func:`learners.registry.make` builds it (the registry entry's defaults,
        then ``residual_options``; a network gets this predictor's ``seed`` and ``training`` unless the options
        set them). The registry is read through :mod:`learners.io`, which it registers itself with."""
        from learners.training import split_options

        registry = io._registry()
        if self.residual not in registry:
            raise ValueError(f"{type(self).__name__}: residual {self.residual!r} is not a registered learner; "
                             f"valid: {', '.join(registry)}")
        cls, kw = registry[self.residual][0], registry[self.residual][1]
        params = cls._param_names()
        opts = {**kw, **(self.residual_options or {})}
        if "seed" in params:
            opts.setdefault("seed", self.seed)
        if "training" in params:
            opts, training = split_options(opts, self.training)
            opts["training"] = training
        bad = sorted(set(opts) - set(params))
        if bad:
            raise ValueError(f"{type(self).__name__}: residual {self.residual!r} has no option(s) {bad}")
        obj = cls(**opts)
        obj.name = self.residual
        return obj

    def mean_prediction(self, ws: WindowSet) -> np.ndarray:
        """The mean part [Nm] (B, n): physics, or persistence / 0 (module docstring)."""
        if self.mean == "physics":
            p = self.physics_
            return p.cls_persistence(ws) if is_forecast(ws.task) else p.cls_target(ws)
        if is_forecast(ws.task):
            return np.asarray(ws.tau_last, dtype=np.float64)
        return np.zeros(ws.y.shape, dtype=np.float64)

    def _residual_windows(self, ws: WindowSet) -> WindowSet:
        """``ws`` with the mean's residual ``y - mean(ws)`` [Nm] as its target: what the learner fits."""
        return replace(ws, y=np.asarray(ws.y, dtype=np.float64) - self.mean_prediction(ws))

    # --- fit / predict -------------------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None) -> ResidualModel:
        """Fit the mean, the learner on its residual, then the shrinkage on ``val`` (else on the last 20 % of
        ``train``, the block a network validates on)."""
        if self.mean not in MEANS:
            raise ValueError(f"{type(self).__name__}: mean must be one of {MEANS}, got {self.mean!r}")
        forecast = is_forecast(train.task)
        self._check_fit(train, val, need_tau_last=forecast)
        if self.mean == "physics":
            self.physics_ = self._physics().fit(train)
        learner = self._learner()
        learner.fit(self._residual_windows(train), None if val is None else self._residual_windows(val))
        self.residual_ = learner
        if val is None:
            val = _tail(train, max(1, int(round(0.2 * len(train)))))
        r = np.asarray(val.y, dtype=np.float64) - self.mean_prediction(val)
        self.shrink_ = fit_shrinkage(r, learner.predict(val)) if self.shrink else np.ones(train.n_joints)
        self.task_ = train.task
        self.n_joints_ = train.n_joints
        self.window_ = int(train.x.shape[1])
        return self

    def predict(self, ws: WindowSet) -> np.ndarray:
        """Joint torques at t+1 [Nm] (B, n): mean + shrunk residual."""
        self._check_fitted()
        self._check(ws, need_tau_last=is_forecast(self.task_))
        return self.mean_prediction(ws) + self.shrink_ * self.residual_.predict(ws)

    # --- what the run records of a network residual (its learning curve, size) ------------------------------------
    @property
    def training_(self) -> dict | None:
        """The learner's training record (learning curve, convergence), None for a learner without one."""
        return getattr(self.residual_, "training_", None)

    @property
    def history_(self) -> list | None:
        return getattr(self.residual_, "history_", None)

    @property
    def n_parameters_(self) -> int | None:
        return getattr(self.residual_, "n_parameters_", None)

    # --- save / load ---------------------------------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        state = {"task_": self.task_, "n_joints_": self.n_joints_, "window_": self.window_, "shrink_": self.shrink_,
                 "residual_": self.residual_._get_state()}
        if self.mean == "physics":
            state["physics_"] = self.physics_._get_state()
        return state

    def _set_state(self, state: dict[str, Any]) -> None:
        self.task_, self.n_joints_, self.window_ = state["task_"], state["n_joints_"], state["window_"]
        self.shrink_ = np.asarray(state["shrink_"], dtype=np.float64)
        self.residual_ = self._learner()
        self.residual_._set_state(state["residual_"])
        if self.mean == "physics":
            self.physics_ = self._physics()
            self.physics_._set_state(state["physics_"])
