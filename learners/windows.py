"""The window contract the learners consume (the learners own it; :mod:`benchmark.data.windows` builds it).

Tasks and their information sets (what a predictor may see when it predicts ``tau(t+1)``):

* ``forecast`` (the paper's one-step task, strictly causal): ``x[b]`` holds rows ``t-W+1 .. t`` of
  ``[q, qd, qdd, tau]``; nothing after ``t``. Every predictor, classical ones included, sees only this.
* ``forecast_planned`` (the forecast with the planned next state, as a controller knows its trajectory): the
  kinematic columns are shifted one step ahead, ``x[b, i] = [q, qd, qdd](t-W+2+i), tau(t-W+1+i)``, so the last row
  holds the planned ``[q, qd, qdd](t+1)`` and the measured ``tau(t)``. Every predictor, networks included, gets it.
* ``inverse_dynamics``: ``x[b]`` holds kinematics of rows ``t-W+2 .. t+1`` (no torque), target ``tau(t+1)``.

Feature layout (one place for it): signal-major, joint-minor. With ``n`` joints the forecast features are
``[q_1..q_n, qd_1..qd_n, qdd_1..qdd_n, tau_1..tau_n]`` (``4 n``) and the inverse-dynamics features are the first
``3 n`` of those. ``k_next[b]`` holds ``[q, qd, qdd](t+1)``: the *training* targets' kinematics, which identification
may use (they are training data); no predictor reads it at prediction time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TASKS = ("forecast", "forecast_planned", "inverse_dynamics")
FORECAST_TASKS = ("forecast", "forecast_planned")
#: the information set of each task, as every table states it
INFORMATION = {
    "forecast": "every predictor sees samples up to t only (strictly causal)",
    "forecast_planned": "every predictor sees samples up to t plus the planned q, qd, qdd at t+1",
    "inverse_dynamics": "kinematics up to t+1, no measured torque",
}
SIGNALS = ("q", "qd", "qdd", "tau")


def feature_index(signal: str, joint: int, n_joints: int = 6) -> int:
    """Column of ``signal`` for ``joint`` (0-based) in the feature layout."""
    if signal not in SIGNALS:
        raise ValueError(f"unknown signal {signal!r}; expected one of {SIGNALS}")
    return SIGNALS.index(signal) * n_joints + joint


@dataclass
class WindowSet:
    """Windows of one or more clips. ``x`` may be a strided view (read-only) of the clip arrays."""

    x: np.ndarray  # (B, W, F) float
    y: np.ndarray  # (B, n) Nm, torque at t+1
    k_next: np.ndarray  # (B, 3n) [q, qd, qdd] at t+1
    task: str  # "forecast" | "inverse_dynamics"
    tau_last: np.ndarray | None = None  # (B, n) torque at t (forecast task), for persistence and increments
    clip_id: np.ndarray | None = None  # (B,) which clip each window came from
    moving: np.ndarray | None = None  # (B,) bool, the arm moves at t+1
    #: (B, n) Nm, a mean model's torque at the window's last row, computed from the window: what a composition
    #: (:class:`learners.residual.ResidualModel`) hands its residual learner as a feature; None elsewhere
    prior: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.y.shape[1])




def is_forecast(task: str) -> bool:
    """Does ``task`` have the measured torque up to ``t`` in its input (and a persistence floor)?"""
    return task in FORECAST_TASKS


def n_features(task: str, n_joints: int) -> int:
    """Features per time step of the windows of ``task``: ``4 n`` (forecast tasks) or ``3 n`` (inverse dynamics)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    return 4 * n_joints if is_forecast(task) else 3 * n_joints


def kinematics_rows(ws: WindowSet) -> tuple[np.ndarray, np.ndarray]:
    """Kinematics ``[q, qd, qdd]`` (B, 3n) of the last two window rows: ``(last, before_last)``.

    forecast: ``(t, t-1)``; forecast_planned: ``(t+1 planned, t)``; inverse dynamics: ``(t+1, t)``."""
    k = 3 * ws.n_joints
    return np.asarray(ws.x[:, -1, :k], dtype=np.float64), np.asarray(ws.x[:, -2, :k], dtype=np.float64)


def optimised_input(ws: WindowSet, joint: int, flat: bool = True) -> np.ndarray:
    """The paper's per-joint input: joint ``joint`` (0-based) gets joints ``joint..n-1`` of every signal.

    ``flat=False`` returns a view ``(B, W, S, n - joint)`` (S signals); ``flat=True`` the layout ``(B, W,
    S (n - joint))``, signal-major as :func:`feature_index` (a copy: the columns are not equally spaced).
    The target of that model is ``ws.y[:, joint]``.
    """
    n = ws.n_joints
    if not 0 <= joint < n:
        raise ValueError(f"joint must be in 0..{n - 1}, got {joint}")
    B, W, F = ws.x.shape
    S = F // n
    v = ws.x.reshape(B, W, S, n)[..., joint:]  # splitting the unit-strided feature axis: a view
    return v.reshape(B, W, S * (n - joint)) if flat else v

