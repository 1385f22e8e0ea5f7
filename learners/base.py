"""The one interface every predictor follows (scikit-learn conventions).

* ``__init__`` only stores hyperparameters (keyword arguments, exposed by :meth:`Predictor.get_params`).
* ``fit(train, val=None) -> self`` learns from :class:`benchmark.data.windows.WindowSet` windows; the task
  (``"forecast"`` or ``"inverse_dynamics"``) is taken from the training windows. Learned state ends in ``_``.
* ``predict(ws) -> (B, n)`` joint torques [Nm] at ``t+1``; it validates the windows (task, shapes, window length)
  and raises :class:`ValueError` saying what it expected.
* ``save(path)`` / :func:`load` store and restore a fitted predictor (hyperparameters + learned state, i.e. network
  weights and input/target scaling) in one file. The file is a pickle (``torch.save``): load only files you trust.
"""

from __future__ import annotations

import inspect
import os
from typing import Any, ClassVar

import numpy as np

from benchmark.data.windows import TASKS, WindowSet

FORMAT = "torquebench-predictor"
FORMAT_VERSION = 1


def n_features(task: str, n_joints: int) -> int:
    """Features per time step of the windows of ``task``: ``4 n`` (forecast) or ``3 n`` (inverse dynamics)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    return 4 * n_joints if task == "forecast" else 3 * n_joints


def check_windows(ws: WindowSet, *, tasks: tuple[str, ...] = TASKS, task: str | None = None,
                  n_joints: int | None = None, window: int | None = None, need_y: bool = False,
                  need_tau_last: bool = False, who: str = "predictor") -> None:
    """Validate a :class:`WindowSet`; raise ``ValueError`` naming what was expected.

    ``tasks``: tasks the predictor supports; ``task``/``n_joints``/``window``: values fixed at fit time.
    """
    if not isinstance(ws, WindowSet):
        raise ValueError(f"{who}: expected a benchmark.data.windows.WindowSet, got {type(ws).__name__}")
    if ws.task not in tasks:
        raise ValueError(f"{who}: supports task(s) {tasks}, got windows of task {ws.task!r}")
    if task is not None and ws.task != task:
        raise ValueError(f"{who}: was fitted on task {task!r}, got windows of task {ws.task!r}")
    x = ws.x
    if x.ndim != 3:
        raise ValueError(f"{who}: expected x of shape (B, W, F), got shape {x.shape}")
    b = x.shape[0]
    if ws.y.ndim != 2 or ws.y.shape[0] != b:
        raise ValueError(f"{who}: expected y of shape (B={b}, n), got shape {ws.y.shape}")
    n = ws.y.shape[1]
    if n_joints is not None and n != n_joints:
        raise ValueError(f"{who}: was fitted on {n_joints} joints, got y of shape {ws.y.shape}")
    f = n_features(ws.task, n)
    if x.shape[2] != f:
        raise ValueError(f"{who}: task {ws.task!r} with {n} joints expects x of shape (B, W, {f}), "
                         f"got {x.shape}")
    if window is not None and x.shape[1] != window:
        raise ValueError(f"{who}: was fitted on windows of length W={window}, got x of shape {x.shape}")
    if ws.k_next.shape != (b, 3 * n):
        raise ValueError(f"{who}: expected k_next of shape ({b}, {3 * n}), got {ws.k_next.shape}")
    if need_tau_last:
        if ws.tau_last is None:
            raise ValueError(f"{who}: needs tau_last (B, {n}) (torque at t), the windows have none")
        if ws.tau_last.shape != (b, n):
            raise ValueError(f"{who}: expected tau_last of shape ({b}, {n}), got {ws.tau_last.shape}")
    if need_y and not np.all(np.isfinite(ws.y)):
        raise ValueError(f"{who}: training targets y contain non-finite values")


class Predictor:
    """Base class. Subclasses implement ``fit``, ``predict``, ``_get_state`` and ``_set_state``."""

    #: tasks the predictor supports
    tasks: ClassVar[tuple[str, ...]] = TASKS
    #: registry name (set by :mod:`learners.registry` when built by name; informational)
    name: str | None = None

    # --- hyperparameters ---------------------------------------------------------------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

    def get_params(self) -> dict[str, Any]:
        """Constructor arguments (the hyperparameters) of this predictor."""
        return {k: getattr(self, k) for k in self._param_names()}

    def set_params(self, **params: Any) -> Predictor:
        valid = set(self._param_names())
        for k, v in params.items():
            if k not in valid:
                raise ValueError(f"{type(self).__name__}: unknown parameter {k!r}; valid: {sorted(valid)}")
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items() if k != "robot")
        return f"{type(self).__name__}({args})"

    # --- learning ----------------------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None) -> Predictor:  # pragma: no cover - abstract
        raise NotImplementedError

    def predict(self, ws: WindowSet) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def is_fitted(self) -> bool:
        return getattr(self, "task_", None) is not None

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise ValueError(f"{type(self).__name__} is not fitted: call fit(train_windows) first")

    def _check(self, ws: WindowSet, *, fitting: bool = False, need_tau_last: bool = False) -> None:
        who = type(self).__name__
        if fitting:
            check_windows(ws, tasks=self.tasks, need_y=True, need_tau_last=need_tau_last, who=who)
        else:
            self._check_fitted()
            check_windows(ws, tasks=self.tasks, task=self.task_, n_joints=self.n_joints_,
                          window=getattr(self, "window_", None), need_tau_last=need_tau_last, who=who)

    # --- persistence -------------------------------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _set_state(self, state: dict[str, Any]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def save(self, path: str | os.PathLike) -> None:
        """Write hyperparameters + learned state (weights, scaling, identified model) to ``path``."""
        import torch

        self._check_fitted()
        blob = {"format": FORMAT, "version": FORMAT_VERSION,
                "class": f"{type(self).__module__}.{type(self).__qualname__}",
                "params": self.get_params(), "name": self.name, "state": self._get_state()}
        torch.save(blob, os.fspath(path))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Predictor:
        """Restore a predictor written by :meth:`save` (any class when called on :class:`Predictor`)."""
        obj = load(path)
        if not isinstance(obj, cls):
            raise ValueError(f"{os.fspath(path)} holds a {type(obj).__name__}, not a {cls.__name__}")
        return obj


def load(path: str | os.PathLike) -> Predictor:
    """Restore any predictor written by :meth:`Predictor.save`. Trusted files only (pickle)."""
    import importlib

    import torch

    blob = torch.load(os.fspath(path), map_location="cpu", weights_only=False)
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(path)} is not a saved torquebench predictor")
    if blob.get("version") != FORMAT_VERSION:
        raise ValueError(f"{os.fspath(path)}: format version {blob.get('version')}, expected {FORMAT_VERSION}")
    mod_name, _, cls_name = blob["class"].rpartition(".")
    cls = getattr(importlib.import_module(mod_name), cls_name)
    obj = cls(**blob["params"])
    obj.name = blob.get("name")
    obj._set_state(blob["state"])
    return obj
