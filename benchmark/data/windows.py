"""Sliding windows for the two tasks, in the paper's serialisation ``batch x window x feature``.

Feature layout (one place for it): signal-major, joint-minor. With ``n`` joints the forecast features are
``[q_1..q_n, qd_1..qd_n, qdd_1..qdd_n, tau_1..tau_n]`` (24 for six joints) and the inverse-dynamics features are
the first ``3 n`` of those (no torque).

* ``forecast`` (the paper's task): ``x[b]`` holds rows ``t-W+1 .. t`` (kinematics and measured torque),
  target ``y[b] = tau(t+1)``. ``k_next[b]`` holds ``[q, qd, qdd](t+1)``, the planned kinematics of the target
  instant, which only the classical models (and classical + residual persistence) use.
* ``inverse_dynamics``: ``x[b]`` holds kinematics of rows ``t-W+2 .. t+1`` (no torque), target ``tau(t+1)``;
  ``k_next[b] = x[b, -1]``.

Construction (:func:`make_windows`): per clip, ``x`` is a read-only strided view
(``numpy.lib.stride_tricks.sliding_window_view``) of one ``(T, F)`` feature array -- no per-window copy; ``y``,
``k_next``, ``tau_last`` are slices (views) of the clip arrays. Windows never cross clip boundaries: with several
clips each clip gets its own view and the views are concatenated by one vectorised copy (``np.concatenate``; a
``(B, W, F)`` array, W times the clip data) -- numpy cannot express windows of several clips without the
boundary-crossing ones as a single strided view. Pass ``concat=False`` to get one view-based WindowSet per clip
instead (no copy at all). Window lengths 4..24 (the paper's sweep) are accepted; others raise.
The paper's optimised input (Section V.B: joint ``i`` gets joints ``i..n`` of every signal) is
:func:`optimised_input`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

TASKS = ("forecast", "inverse_dynamics")
WINDOW_RANGE = (4, 24)  # the paper's sweep (Fig. 5)
REST_QD = 1e-3  # rad/s; a sample is "moving" when some |qd| exceeds this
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


def _features(p, task: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(features (T, F), kin (T, 3n), tau (T, n), qd (T, n))`` of a prepared clip, contiguous float64."""
    kin = np.ascontiguousarray(np.concatenate([p.q, p.qd, p.qdd], axis=1), dtype=float)
    tau = np.ascontiguousarray(p.tau, dtype=float)
    feat = np.ascontiguousarray(np.concatenate([kin, tau], axis=1)) if task == "forecast" else kin
    return feat, kin, tau, np.asarray(p.qd, float)


def _one(p, window: int, task: str, clip_index: int) -> WindowSet | None:
    feat, kin, tau, qd = _features(p, task)
    T = feat.shape[0]
    n = tau.shape[1]
    if task == "forecast":
        B = T - window  # window ends at e = W-1 .. T-2, target at e+1
        if B <= 0:
            return None
        view = sliding_window_view(feat, window, axis=0)[:B]  # (B, F, W), read-only
        x = view.transpose(0, 2, 1)
        y, k_next, tau_last = tau[window:], kin[window:], tau[window - 1 : T - 1]
        moving = np.abs(qd[window:]).max(axis=1) > REST_QD
    else:
        B = T - window + 1  # window ends at e = W-1 .. T-1, target at e
        if B <= 0:
            return None
        x = sliding_window_view(feat, window, axis=0).transpose(0, 2, 1)
        y, k_next, tau_last = tau[window - 1 :], kin[window - 1 :], None
        moving = np.abs(qd[window - 1 :]).max(axis=1) > REST_QD
    assert x.shape == (B, window, feat.shape[1]) and y.shape == (B, n)
    return WindowSet(x=x, y=y, k_next=k_next, task=task, tau_last=tau_last,
                     clip_id=np.full(B, clip_index, dtype=np.int32), moving=moving)


def make_windows(clips, window: int, task: str = "forecast", filter: str | None = None, concat: bool = True
                 ) -> WindowSet | list[WindowSet]:
    """Windows of one or several clips for ``task``.

    ``clips``: a :class:`~benchmark.data.preprocess.Prepared`, a raw :class:`~benchmark.data.schema.Clip` (then
    preprocessed with ``filter``, default causal for the forecast task and zero-phase for inverse dynamics), or a
    sequence of them. ``clip_id`` numbers the clips in the given order. Clips shorter than a window contribute none.
    """
    from benchmark.data.preprocess import DEFAULT_FILTER, Prepared, prepare
    from benchmark.data.schema import Clip

    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    if not (isinstance(window, (int, np.integer)) and WINDOW_RANGE[0] <= window <= WINDOW_RANGE[1]):
        raise ValueError(f"window must be an integer in {WINDOW_RANGE[0]}..{WINDOW_RANGE[1]}, got {window!r}")
    items: Sequence = [clips] if isinstance(clips, (Prepared, Clip)) else list(clips)
    if not items:
        raise ValueError("no clips given")
    kind = filter or DEFAULT_FILTER[task]
    preps = [prepare(c, filter=kind) if isinstance(c, Clip) else c for c in items]
    sets = [w for k, p in enumerate(preps) if (w := _one(p, int(window), task, k)) is not None]
    if not sets:
        raise ValueError(f"no clip is longer than the window ({window} samples)")
    if not concat:
        return sets
    if len(sets) == 1:
        return sets[0]
    x = np.concatenate([w.x for w in sets])
    x.flags.writeable = False
    cat = lambda name: None if getattr(sets[0], name) is None else np.concatenate(  # noqa: E731
        [getattr(w, name) for w in sets])
    return WindowSet(x=x, y=cat("y"), k_next=cat("k_next"), task=task, tau_last=cat("tau_last"),
                     clip_id=cat("clip_id"), moving=cat("moving"))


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

