"""Sliding windows for the two tasks, in the paper's serialisation ``batch x window x feature``.

Feature layout (one place for it): signal-major, joint-minor. With ``n`` joints the forecast features are
``[q_1..q_n, qd_1..qd_n, qdd_1..qdd_n, tau_1..tau_n]`` (24 for six joints) and the inverse-dynamics features are
the first ``3 n`` of those (no torque).

* ``forecast`` (the paper's task): ``x[b]`` holds rows ``t-W+1 .. t`` (kinematics and measured torque),
  target ``y[b] = tau(t+1)``. ``k_next[b]`` holds ``[q, qd, qdd](t+1)``, the planned kinematics of the target
  instant, which only the classical models (and classical + residual persistence) use.
* ``inverse_dynamics``: ``x[b]`` holds kinematics of rows ``t-W+2 .. t+1`` (no torque), target ``tau(t+1)``;
  ``k_next[b] = x[b, -1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TASKS = ("forecast", "inverse_dynamics")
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

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.y.shape[1])
