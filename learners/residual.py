"""A mean + a learned residual, shrunk on validation: the one composition of every residual model.

:class:`ResidualModel` is ``tau(t+1) = mean(window) + s * g(window)``, a meta-estimator in scikit-learn's sense
(``TransformedTargetRegressor``): it takes its residual learner as a parameter (``residual``, a registry name, with
``residual_options``), fits it on the training windows with the mean's residual ``y - mean`` as their target, and
scales it per joint by ``s`` in [0, 1] on the validation windows (:func:`fit_shrinkage`), so on validation it never
loses to its mean. The registry entries built from it:

* ``hybrid`` / ``hybrid_inc``: rigid_body_lmi (/ classical_persistence) + a CNN-TCN;
* ``gp_residual``, ``rff_residual``: cubic_friction (forecast: classical_persistence) + a kernel model
  (:class:`learners.kernel.KernelPredictor`) whose features include the mean's torque;
* ``gp``: no mean (forecast: persistence) + a sparse GP;
* ``delan_residual``: cubic_friction (forecast: classical_persistence) + a Deep Lagrangian Network.

The parts:

* ``mean="physics"``: the identified rigid body + friction of :class:`learners.physics.ClassicalPredictor`
  (``method``, ``friction``; identified on the training windows only); ``mean="none"``: 0, or ``tau(t)``
  (persistence) in the forecast tasks.
* ``target``: what the mean predicts. ``"auto"``: the physics' torque at t+1 in inverse dynamics, classical +
  residual persistence ``tau(t) + cls(last) - cls(prev)`` in the forecast tasks (``mean="none"``: persistence);
  ``"absolute"``: the physics' torque at t+1 in every task (``mean="none"``: 0); ``"increment"`` (forecast tasks
  only): classical + residual persistence.
* ``residual``: a registered learner. A network learner gets this predictor's ``seed`` and ``training``, and its
  learning curve is this predictor's (:class:`NetworkResidualModel` carries the network tag); a learner that reads
  the mean's torque (``needs_prior``, the kernels' ``features="physics"``) gets it as ``WindowSet.prior``.
* Flat options: :func:`learners.registry.make` routes an option the composition does not have to its residual
  learner (``make("hybrid", conv_channels=32)``, ``make("gp_residual", n_inducing=32)``).
* Predictive std (a learner with ``predict_std``, the GP): the learner's std scaled per joint on the validation
  windows so that 95 % of the validation errors of the shrunk model fall inside ``+-1.96 std``
  (``calibrate_std=True``).

Without validation windows, the learner validates on its own (a network and a kernel model: the last 20 % of the
training windows) and the shrinkage is fitted on that same last block. Every part sees only the window (the
information set of the task); nothing is fitted on test data.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from learners import io
from learners.base import Predictor
from learners.physics import ClassicalPredictor, physics_of
from learners.trainer import DEFAULT_TRAINING
from learners.training import Training
from learners.windows import WindowSet, is_forecast

MEANS = ("physics", "none")
TARGETS = ("auto", "absolute", "increment")


def fit_shrinkage(residual: np.ndarray, learned: np.ndarray) -> np.ndarray:
    """Per-column scale ``s = clip(<r, g> / <g, g>, 0, 1)`` of a learned residual ``g`` towards zero, fitted by
    least squares to the observed residual ``r`` (both (N, n), on validation windows): ``s = 0`` where ``g`` does
    not point along ``r``, never above 1. With ``s`` in [0, 1] chosen this way the validation MSE of ``mean + s g``
    is at most the mean's (``s = 0`` is a candidate), so on validation a composition never loses to its mean."""
    r = np.asarray(residual, dtype=np.float64)
    g = np.asarray(learned, dtype=np.float64)
    if r.shape != g.shape or r.ndim != 2:
        raise ValueError(f"fit_shrinkage: residual {r.shape} and learned {g.shape} must be the same (N, n)")
    gg = (g * g).sum(axis=0)
    s = np.where(gg > 0, (r * g).sum(axis=0) / np.where(gg > 0, gg, 1.0), 0.0)
    return np.clip(s, 0.0, 1.0)


def tail(ws: WindowSet, n: int) -> WindowSet:
    """The last ``n`` windows of ``ws``."""
    def cut(a):
        return None if a is None else a[len(ws) - n:]

    return WindowSet(x=ws.x[len(ws) - n:], y=ws.y[len(ws) - n:], k_next=ws.k_next[len(ws) - n:], task=ws.task,
                     tau_last=cut(ws.tau_last), clip_id=cut(ws.clip_id), moving=cut(ws.moving), prior=cut(ws.prior))


class ResidualModel(Predictor):
    """Mean + a registered residual learner, shrunk per joint on validation (module docstring).

    ``mean``: ``"physics" | "none"``; ``target``: ``"auto" | "absolute" | "increment"``; ``residual``: a registry
    name; ``residual_options``: its options (JSON); physics options as :class:`learners.physics.ClassicalPredictor`
    (``method``, ``friction``, ``robot``, ``identify_kwargs``, ``max_samples``); ``seed``: the learner's and the
    identification subset's; ``training``: given to a network learner; ``shrink=False``: ``s = 1``;
    ``calibrate_std``: scale a predictive std on validation."""

    needs_robot = True
    family = "semi_parametric"
    #: flat options it does not have go to the residual learner (:func:`learners.registry.make`)
    routes_options = True

    def __init__(self, *, mean: str = "physics", target: str = "auto", residual: str = "delan",
                 residual_options: dict | None = None, method: str = "lmi", friction: str = "cubic", robot=None,
                 identify_kwargs: dict | None = None, max_samples: int | None = None, seed: int = 0,
                 training: Training = DEFAULT_TRAINING, shrink: bool = True, calibrate_std: bool = True) -> None:
        self.mean = mean
        self.target = target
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
        self.calibrate_std = calibrate_std

    # --- parts ---------------------------------------------------------------------------------------------------
    def _physics(self) -> ClassicalPredictor:
        return physics_of(self)

    def _learner(self) -> Predictor:
        """The residual learner, built as :func:`learners.registry.make` builds it (the registry entry's defaults,
        then ``residual_options``; it gets this predictor's ``seed``, and a network its ``training``, unless the
        options set them). The registry is read through :mod:`learners.io`, which it registers itself with."""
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
        if cls.is_network:
            opts, training = split_options(opts, self.training)
            opts["training"] = training
        bad = sorted(set(opts) - set(params))
        if bad:
            raise ValueError(f"{type(self).__name__}: residual {self.residual!r} has no option(s) {bad}")
        obj = cls(**opts)
        obj.name = self.residual
        return obj

    def _increment(self, task: str) -> bool:
        """Does the mean carry tau(t) (persistence, or classical + residual persistence) in ``task``?"""
        return self.target == "increment" or (self.target == "auto" and is_forecast(task))

    def mean_prediction(self, ws: WindowSet) -> np.ndarray:
        """The mean part [Nm] (B, n) (module docstring: ``mean`` and ``target``)."""
        increment = self._increment(ws.task)
        if self.mean == "physics":
            p = self.physics_
            return p.cls_persistence(ws) if increment else p.cls_target(ws)
        if increment:
            return np.asarray(ws.tau_last, dtype=np.float64)
        return np.zeros(ws.y.shape, dtype=np.float64)

    def _for_learner(self, ws: WindowSet, learner: Predictor) -> WindowSet:
        """``ws`` as the learner sees it: the mean's residual ``y - mean(ws)`` [Nm] as its target, and the mean's
        torque at the last row as ``prior`` where the learner reads it."""
        prior = None
        if getattr(learner, "needs_prior", False) and self.mean == "physics":
            prior = self.physics_.cls_rows(ws)[0]
        return replace(ws, y=np.asarray(ws.y, dtype=np.float64) - self.mean_prediction(ws), prior=prior)

    def _check_parts(self, task: str) -> None:
        for name, value, allowed in (("mean", self.mean, MEANS), ("target", self.target, TARGETS)):
            if value not in allowed:
                raise ValueError(f"{type(self).__name__}: {name} must be one of {allowed}, got {value!r}")
        if self.target == "increment" and not is_forecast(task):
            raise ValueError(f"{type(self).__name__}: target='increment' needs a forecast task (tau(t) in the "
                             f"input), got task {task!r}")

    # --- fit / predict -------------------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None) -> ResidualModel:
        """Fit the mean, the learner on its residual, then the shrinkage (and the std's scale) on ``val``, else on
        the last block of ``train`` the learner validated on (module docstring)."""
        self._check_parts(train.task)
        self._check_fit(train, val, need_tau_last=is_forecast(train.task))
        if self.mean == "physics":
            self.physics_ = self._physics().fit(train)
        learner = self._learner()
        learner.fit(self._for_learner(train, learner), None if val is None else self._for_learner(val, learner))
        self.residual_ = learner
        if val is None:
            frac = getattr(getattr(learner, "training", None), "val_fraction", 0.2)
            val = tail(train, max(1, int(round(len(train) * frac))))
        val_l = self._for_learner(val, learner)
        r, g = val_l.y, learner.predict(val_l)
        self.task_, self.n_joints_, self.window_ = train.task, train.n_joints, int(train.x.shape[1])
        self.shrink_ = fit_shrinkage(r, g) if self.shrink else np.ones(self.n_joints_)
        self.val_mae_ = {"mean": np.abs(r).mean(axis=0), "unshrunk": np.abs(r - g).mean(axis=0),
                         "model": np.abs(r - self.shrink_ * g).mean(axis=0)}
        self.std_scale_ = np.ones(self.n_joints_)
        std = self._learner_std(val_l)
        if std is not None and self.calibrate_std:
            z = np.abs(r - self.shrink_ * g) / std
            self.std_scale_ = np.maximum(np.quantile(z, 0.95, axis=0) / 1.96, 1e-6)
        return self

    def _learner_std(self, ws_l: WindowSet) -> np.ndarray | None:
        std_of = getattr(self.residual_, "predict_std", None)
        return std_of(ws_l) if callable(std_of) else None

    def predict(self, ws: WindowSet) -> np.ndarray:
        """Joint torques at t+1 [Nm] (B, n): mean + shrunk residual."""
        self._check_fitted()
        self._check(ws, need_tau_last=is_forecast(self.task_))
        return self.mean_prediction(ws) + self.shrink_ * self.residual_.predict(self._learner_view(ws))

    def predict_std(self, ws: WindowSet) -> np.ndarray | None:
        """Predictive standard deviation [Nm] (B, n) of :meth:`predict`, calibrated on validation (module
        docstring); None for a learner without one."""
        self._check_fitted()
        self._check(ws, need_tau_last=is_forecast(self.task_))
        std = self._learner_std(self._learner_view(ws))
        return None if std is None else std * self.std_scale_

    def _learner_view(self, ws: WindowSet) -> WindowSet:
        """``ws`` with the mean's torque as ``prior`` where the learner reads it (the target is not used)."""
        if getattr(self.residual_, "needs_prior", False) and self.mean == "physics":
            return replace(ws, prior=self.physics_.cls_rows(ws)[0])
        return ws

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
                 "std_scale_": self.std_scale_, "val_mae_": self.val_mae_, "residual_": self.residual_._get_state()}
        if self.mean == "physics":
            state["physics_"] = self.physics_._get_state()
        return state

    def _set_state(self, state: dict[str, Any]) -> None:
        self.task_, self.n_joints_, self.window_ = state["task_"], state["n_joints_"], state["window_"]
        self.shrink_ = np.asarray(state["shrink_"], dtype=np.float64)
        self.std_scale_ = np.asarray(state["std_scale_"], dtype=np.float64)
        self.val_mae_ = state["val_mae_"]
        self.residual_ = self._learner()
        self.residual_._set_state(state["residual_"])
        if self.mean == "physics":
            self.physics_ = self._physics()
            self.physics_._set_state(state["physics_"])


class NetworkResidualModel(ResidualModel):
    """:class:`ResidualModel` whose residual learner is a network (``hybrid``, ``delan_residual``): the same
    composition, tagged ``is_network`` so that the run gives it the ``training`` settings and records its learning
    curve and convergence."""

    is_network = True
