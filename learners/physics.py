"""Predictors built on the identified physics model (:func:`identification.identify.identify`).

They read kinematics from the window only, so they see exactly the information set of the task
(:mod:`learners.windows`): with ``last, prev`` the kinematics of the last two window rows,

* inverse dynamics and ``forecast_planned``: ``last`` is the (planned) state at ``t+1``, ``prev`` the one at ``t``;
* ``forecast`` (strictly causal): ``last`` is the state at ``t``, ``prev`` at ``t-1``; nothing of ``t+1`` is known,
  so the model's torque is extrapolated one step linearly, ``cls(t+1) ~ 2 cls(t) - cls(t-1)``.

* :class:`ClassicalPredictor`: the identified rigid body (+ friction), ``cls(last)`` (extrapolated in the causal
  forecast); it ignores the measured torque. Registry: ``rigid_body_ols`` / ``rigid_body_lmi`` (viscous + Coulomb +
  offset friction columns, the usual identification model) and ``cubic_friction`` (LMI rigid body + the cubic
  friction of the paper's ref. [11]).
* :class:`ClassicalPersistencePredictor`: classical + residual persistence, forecast tasks only,
  ``tau(t+1) = tau(t) + cls(last) - cls(prev)``: the model error is assumed to persist one step, only the modelled
  change is added (planned: the change from ``t`` to ``t+1``; causal: the last observed change, carried forward).
* :class:`HybridPredictor`: identified physics + a CNN-TCN trained on its residual, ``tau(t+1) = cls + s net(x)``,
  by composition: it holds a :class:`ClassicalPredictor` (``physics_``) and a :class:`learners.tcn.CNNTCNPredictor`
  (``net_``, trained on the windows with the physics' residual as their target); with ``target="increment"``
  (forecast tasks) the physics part is :class:`ClassicalPersistencePredictor` and the network learns the residual
  of classical + residual persistence instead. ``s`` (per joint, in [0, 1]) shrinks the residual towards zero
  where it does not help on the validation windows (:func:`fit_shrinkage`; ``shrink=False``: ``s = 1``), so the
  hybrid does not lose to its physics on validation. The kernel residuals of :mod:`learners.semiparametric` shrink
  the same way.

Identification samples are the training windows' target instants ``(k_next, y)`` (each window contributes its own
``t+1``, so no sample is counted twice in windows of consecutive ``t``); ``max_samples`` takes a fixed random subset.
``robot`` (a :class:`identification.robot.RobotModel`) defaults to the nominal CURA6.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from learners.base import Predictor
from learners.tcn import CNNTCNPredictor
from learners.trainer import DEFAULT_TRAINING, TARGETS
from learners.training import Training
from learners.windows import FORECAST_TASKS, WindowSet, is_forecast, kinematics_rows


def _robot(robot):
    if robot is None:
        from identification.cura6 import cura6

        return cura6()
    return robot


def _split(k: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = np.asarray(k, dtype=np.float64)
    return k[:, :n], k[:, n:2 * n], k[:, 2 * n:3 * n]


def identify_from_windows(robot, train: WindowSet, method: str, friction: str, identify_kwargs: dict | None,
                          max_samples: int | None, seed: int):
    """Identify on the target instants ``(k_next, y)`` of ``train``; returns the IdentifiedModel."""
    from identification.identify import identify

    idx = np.arange(len(train))
    if max_samples is not None and idx.size > max_samples:
        idx = np.sort(np.random.default_rng(seed).choice(idx, size=max_samples, replace=False))
    q, qd, qdd = _split(train.k_next[idx], train.n_joints)
    if robot.n != train.n_joints:
        raise ValueError(f"robot {robot.name!r} has {robot.n} joints, the windows {train.n_joints}")
    return identify(robot, q, qd, qdd, np.asarray(train.y[idx], dtype=np.float64), method=method,
                    friction=friction, **(identify_kwargs or {}))


def physics_of(owner: Predictor, cls: type | None = None) -> ClassicalPredictor:
    """A new :class:`ClassicalPredictor` (or ``cls``, a subclass) with the physics options ``owner`` holds under the
    same names (``method``, ``friction``, ``robot``, ``identify_kwargs``, ``max_samples``, ``seed``): the physics
    part of a composition (the hybrid, the kernel residuals, :class:`learners.residual.ResidualModel`)."""
    cls = cls or ClassicalPredictor
    return cls(**{k: getattr(owner, k) for k in cls._param_names()})


class ClassicalPredictor(Predictor):
    """Identified rigid body + friction at the target instant. ``method``: ``"ols" | "wls" | "lmi"``;
    ``friction``: ``"none" | "viscous_coulomb" | "cubic" | "stribeck"``; ``identify_kwargs``: passed on to
    :func:`identification.identify.identify` (e.g. ``regularization``, ``prior``)."""

    family = "classical"

    needs_robot = True

    def __init__(self, *, method: str = "lmi", friction: str = "viscous_coulomb", robot=None,
                 identify_kwargs: dict | None = None, max_samples: int | None = None, seed: int = 0) -> None:
        self.method = method
        self.friction = friction
        self.robot = robot
        self.identify_kwargs = identify_kwargs
        self.max_samples = max_samples
        self.seed = seed

    def _identify(self, train: WindowSet) -> None:
        self.robot_ = _robot(self.robot)
        self.model_ = identify_from_windows(self.robot_, train, self.method, self.friction, self.identify_kwargs,
                                            self.max_samples, self.seed)

    def cls_rows(self, ws: WindowSet) -> tuple[np.ndarray, np.ndarray]:
        """Identified model [Nm] (B, n) at the kinematics of the last two window rows ``(last, prev)``."""
        last, prev = kinematics_rows(ws)
        n = ws.n_joints
        both = self.model_.predict(*_split(np.concatenate([last, prev]), n))
        return both[:len(ws)], both[len(ws):]

    def cls_target(self, ws: WindowSet) -> np.ndarray:
        """The model's torque at t+1 [Nm] (B, n) from what the task lets it see (extrapolated when causal)."""
        last, prev = self.cls_rows(ws)
        return 2.0 * last - prev if ws.task == "forecast" else last

    def cls_persistence(self, ws: WindowSet) -> np.ndarray:
        """Classical + residual persistence ``tau(t) + cls(last) - cls(prev)`` [Nm] (forecast tasks)."""
        last, prev = self.cls_rows(ws)
        return np.asarray(ws.tau_last, dtype=np.float64) + last - prev

    def fit(self, train: WindowSet, val: WindowSet | None = None) -> ClassicalPredictor:
        self._check(train, fitting=True)
        self._identify(train)
        self.task_ = train.task
        self.n_joints_ = train.n_joints
        return self

    def predict(self, ws: WindowSet) -> np.ndarray:
        self._check(ws)
        return self.cls_target(ws)

    def _get_state(self) -> dict[str, Any]:
        return {"task_": self.task_, "n_joints_": self.n_joints_, "model_": self.model_, "robot_": self.robot_}

    def _set_state(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            setattr(self, k, v)


class ClassicalPersistencePredictor(ClassicalPredictor):
    """Classical + residual persistence ``tau(t) + cls(t+1) - cls(t)`` [Nm], forecast task only."""

    tasks = FORECAST_TASKS

    def fit(self, train: WindowSet, val: WindowSet | None = None) -> ClassicalPersistencePredictor:
        self._check(train, fitting=True, need_tau_last=True)
        self._identify(train)
        self.task_ = train.task
        self.n_joints_ = train.n_joints
        return self

    def predict(self, ws: WindowSet) -> np.ndarray:
        self._check(ws, need_tau_last=True)
        return self.cls_persistence(ws)


class HybridPredictor(Predictor):
    """Identified physics + a CNN-TCN on its residual, by composition: the physics part ``physics_`` (a
    :class:`ClassicalPredictor`; with ``target="increment"`` a :class:`ClassicalPersistencePredictor`, classical +
    residual persistence) is identified on the training windows only, and the network ``net_`` (a
    :class:`learners.tcn.CNNTCNPredictor` with the absolute target) is trained on its residual ``y - physics``:
    ``tau(t+1) = physics + s net``, with ``s`` the per-joint shrinkage of :func:`fit_shrinkage` on validation.

    Physics options as :class:`ClassicalPredictor` (``method``, ``friction``, ``robot``, ``identify_kwargs``,
    ``max_samples``); network and training options as :class:`learners.tcn.CNNTCNPredictor`; ``target``:
    ``"absolute"`` (the physics' torque at t+1) or ``"increment"`` (forecast tasks: classical + residual
    persistence); ``shrink=False``: ``s = 1``."""

    family = "semi_parametric"

    is_network = True
    needs_robot = True

    def __init__(self, *, method: str = "lmi", friction: str = "viscous_coulomb", robot=None,
                 identify_kwargs: dict | None = None, max_samples: int | None = None, conv_channels: int = 64,
                 conv_kernel: int = 3, channels: int = 64, kernel_size: int = 3, dilations=(1, 2, 4, 8),
                 dropout: float = 0.2, target: str = "absolute", inputs: str = "raw", linear_skip: bool = True,
                 fast: bool = True, seed: int = 0, training: Training = DEFAULT_TRAINING, shrink: bool = True) -> None:
        self.method = method
        self.friction = friction
        self.robot = robot
        self.identify_kwargs = identify_kwargs
        self.max_samples = max_samples
        self.conv_channels = conv_channels
        self.conv_kernel = conv_kernel
        self.channels = channels
        self.kernel_size = kernel_size
        self.dilations = dilations
        self.dropout = dropout
        self.target = target
        self.inputs = inputs
        self.linear_skip = linear_skip
        self.fast = fast
        self.seed = seed
        self.training = training
        self.shrink = shrink

    # --- parts ---------------------------------------------------------------------------------------------------
    def _physics(self) -> ClassicalPredictor:
        return physics_of(self, ClassicalPersistencePredictor if self.target == "increment" else ClassicalPredictor)

    def _net(self) -> CNNTCNPredictor:
        params = {k: getattr(self, k) for k in CNNTCNPredictor._param_names()}
        net = CNNTCNPredictor(**{**params, "target": "absolute"})  # the physics part carries the increment
        net.name = self.name
        return net

    def _residual_windows(self, ws: WindowSet) -> WindowSet:
        """``ws`` with the physics' residual ``y - physics(ws)`` [Nm] as its target: what the network learns."""
        return replace(ws, y=np.asarray(ws.y, dtype=np.float64) - self.physics_.predict(ws))

    def _learned(self, ws: WindowSet) -> np.ndarray:
        """The network's residual [Nm] (B, n), unshrunk."""
        return self.net_.y_scaler_.inverse(self.net_.predict_standardised(ws))

    # --- fit / predict -------------------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None) -> HybridPredictor:
        """Identify, train the network on the residual, then shrink the residual per joint on ``val`` (else on
        the last ``training.val_fraction`` of ``train``, the block the network validated on), see
        :func:`fit_shrinkage`."""
        if self.target not in TARGETS:
            raise ValueError(f"{type(self).__name__}: target must be one of {TARGETS}, got {self.target!r}")
        increment = self.target == "increment"
        if increment and not is_forecast(train.task):
            raise ValueError(f"{type(self).__name__}: target='increment' needs the forecast task (tau(t) in the "
                             f"input), got task {train.task!r}")
        self._check(train, fitting=True, need_tau_last=increment)
        self.physics_ = self._physics().fit(train)
        net = self._net()
        net.fit(self._residual_windows(train), None if val is None else self._residual_windows(val))
        self.net_ = net
        if val is None:
            n_val = max(1, int(round(len(train) * net.training.val_fraction)))
            val = _tail(train, n_val)
        r = np.asarray(val.y, dtype=np.float64) - self.physics_.predict(val)
        self.shrink_ = fit_shrinkage(r, self._learned(val)) if self.shrink else np.ones(train.n_joints)
        self.task_ = train.task
        self.n_joints_ = train.n_joints
        self.window_ = int(train.x.shape[1])
        return self

    def predict(self, ws: WindowSet) -> np.ndarray:
        """Joint torques at t+1 [Nm], ``(B, n)``: physics + shrunk network residual."""
        self._check(ws, need_tau_last=self.target == "increment")
        return self.physics_.predict(ws) + self.shrink_ * self._learned(ws)

    # --- what the run records of a network (its learning curve, size) ----------------------------------------------
    @property
    def training_(self) -> dict:
        """The network's training record (learning curve, stop reason, convergence)."""
        return self.net_.training_

    @property
    def history_(self) -> list:
        return self.net_.history_

    @property
    def n_parameters_(self) -> int:
        return self.net_.n_parameters_

    # --- save / load ---------------------------------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        return {"task_": self.task_, "n_joints_": self.n_joints_, "window_": self.window_, "shrink_": self.shrink_,
                "physics_": self.physics_._get_state(), "net_": self.net_._get_state()}

    def _set_state(self, state: dict[str, Any]) -> None:
        if "net_" not in state:  # a file saved before the hybrid was a composition: one flat network state
            state = {"task_": state["task_"], "n_joints_": state["n_joints_"], "window_": state["window_"],
                     "shrink_": state.get("shrink_", np.ones(state["n_joints_"])),
                     "physics_": {k: state[k] for k in ("task_", "n_joints_", "model_", "robot_")},
                     "net_": {k: v for k, v in state.items() if k not in ("model_", "robot_", "shrink_")}}
        self.task_, self.n_joints_, self.window_ = state["task_"], state["n_joints_"], state["window_"]
        self.shrink_ = np.asarray(state["shrink_"], dtype=np.float64)
        self.physics_ = self._physics()
        self.physics_._set_state(state["physics_"])
        self.net_ = self._net()
        self.net_._set_state(state["net_"])


def _tail(ws: WindowSet, n: int) -> WindowSet:
    """The last ``n`` windows of ``ws``."""
    def cut(a):
        return None if a is None else a[len(ws) - n:]

    return WindowSet(x=ws.x[len(ws) - n:], y=ws.y[len(ws) - n:], k_next=ws.k_next[len(ws) - n:], task=ws.task,
                     tau_last=cut(ws.tau_last), clip_id=cut(ws.clip_id), moving=cut(ws.moving))


def fit_shrinkage(residual: np.ndarray, learned: np.ndarray) -> np.ndarray:
    """Per-column scale ``s = clip(<r, g> / <g, g>, 0, 1)`` of a learned residual ``g`` towards zero, fitted by
    least squares to the observed residual ``r`` (both (N, n), on validation windows): ``s = 0`` where ``g`` does
    not point along ``r``, never above 1. With ``s`` in [0, 1] chosen this way the validation MSE of ``mean + s g``
    is at most the mean's (``s = 0`` is a candidate), so on validation a hybrid never loses to its physics."""
    r = np.asarray(residual, dtype=np.float64)
    g = np.asarray(learned, dtype=np.float64)
    if r.shape != g.shape or r.ndim != 2:
        raise ValueError(f"fit_shrinkage: residual {r.shape} and learned {g.shape} must be the same (N, n)")
    gg = (g * g).sum(axis=0)
    s = np.where(gg > 0, (r * g).sum(axis=0) / np.where(gg > 0, gg, 1.0), 0.0)
    return np.clip(s, 0.0, 1.0)
