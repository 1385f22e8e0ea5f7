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

The compositions of this physics with a learned residual (the hybrid, the kernel residuals, DeLaN on the residual)
are :class:`learners.residual.ResidualModel`; :func:`physics_of` builds their physics part.

Identification samples are the training windows' target instants ``(k_next, y)`` (each window contributes its own
``t+1``, so no sample is counted twice in windows of consecutive ``t``); ``max_samples`` takes a fixed random subset.
``robot`` (a :class:`identification.robot.RobotModel`) defaults to the nominal CURA6.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners.base import Predictor
from learners.windows import FORECAST_TASKS, WindowSet, kinematics_rows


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
    part of a composition (:class:`learners.residual.ResidualModel`)."""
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
