"""Sliding windows for the tasks, in the paper's serialisation ``batch x window x feature``.

The tasks, their information sets and the feature layout are the learners' contract, defined in
:mod:`learners.windows` (re-exported here); this module builds windows of prepared clips to that contract.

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

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from benchmark.data.motion import moving_mask
from learners.windows import (  # noqa: F401  (re-exported: the contract lives with the learners)
    FORECAST_TASKS,
    INFORMATION,
    SIGNALS,
    TASKS,
    WindowSet,
    feature_index,
    is_forecast,
    optimised_input,
)

WINDOW_RANGE = (4, 24)  # the paper's sweep (Fig. 5)


def _features(p, task: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(features (T, F), kin (T, 3n), tau (T, n), qd (T, n))`` of a prepared clip, contiguous float64.

    ``forecast_planned``: feature row ``j`` is ``[kin(j+1), tau(j)]`` (``T - 1`` rows)."""
    kin = np.ascontiguousarray(np.concatenate([p.q, p.qd, p.qdd], axis=1), dtype=float)
    tau = np.ascontiguousarray(p.tau, dtype=float)
    if task == "forecast":
        feat = np.ascontiguousarray(np.concatenate([kin, tau], axis=1))
    elif task == "forecast_planned":
        feat = np.ascontiguousarray(np.concatenate([kin[1:], tau[:-1]], axis=1))
    else:
        feat = kin
    return feat, kin, tau, np.asarray(p.qd, float)


def _one(p, window: int, task: str, clip_index: int) -> WindowSet | None:
    feat, kin, tau, qd = _features(p, task)
    T = tau.shape[0]
    n = tau.shape[1]
    if is_forecast(task):
        B = T - window  # window ends at e = W-1 .. T-2, target at e+1
        if B <= 0:
            return None
        view = sliding_window_view(feat, window, axis=0)[:B]  # (B, F, W), read-only
        x = view.transpose(0, 2, 1)
        y, k_next, tau_last = tau[window:], kin[window:], tau[window - 1 : T - 1]
        moving = moving_mask(qd)[window:]  # benchmark.data.motion: |qd_j| > 4 sigma_j on some joint
    else:
        B = T - window + 1  # window ends at e = W-1 .. T-1, target at e
        if B <= 0:
            return None
        x = sliding_window_view(feat, window, axis=0).transpose(0, 2, 1)
        y, k_next, tau_last = tau[window - 1 :], kin[window - 1 :], None
        moving = moving_mask(qd)[window - 1 :]  # benchmark.data.motion
    assert x.shape == (B, window, feat.shape[1]) and y.shape == (B, n)
    return WindowSet(x=x, y=y, k_next=k_next, task=task, tau_last=tau_last,
                     clip_id=np.full(B, clip_index, dtype=np.int32), moving=moving)


def make_windows(clips, window: int, task: str = "forecast", filter: str | None = None, concat: bool = True,
                 cutoff_hz: float | None = None) -> WindowSet | list[WindowSet]:
    """Windows of one or several clips for ``task``.

    ``clips``: a :class:`~benchmark.data.preprocess.Prepared`, a raw :class:`~benchmark.data.schema.Clip` (then
    preprocessed with ``filter``, default causal for the forecast task and zero-phase for inverse dynamics), or a
    sequence of them; ``cutoff_hz``: the acceleration filter's cut-off for raw clips (default
    :data:`benchmark.data.preprocess.DEFAULT_CUTOFF_HZ`). ``clip_id`` numbers the clips in the given order. Clips
    shorter than a window contribute none.
    """
    from benchmark.data.preprocess import DEFAULT_CUTOFF_HZ, DEFAULT_FILTER, Prepared, prepare
    from benchmark.data.schema import Clip

    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    if not (isinstance(window, (int, np.integer)) and WINDOW_RANGE[0] <= window <= WINDOW_RANGE[1]):
        raise ValueError(f"window must be an integer in {WINDOW_RANGE[0]}..{WINDOW_RANGE[1]}, got {window!r}")
    items: Sequence = [clips] if isinstance(clips, (Prepared, Clip)) else list(clips)
    if not items:
        raise ValueError("no clips given")
    kind = filter or DEFAULT_FILTER[task]
    cut = DEFAULT_CUTOFF_HZ if cutoff_hz is None else float(cutoff_hz)
    preps = [prepare(c, filter=kind, cutoff_hz=cut) if isinstance(c, Clip) else c for c in items]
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


def max_window(cfg: dict) -> int:
    """The longest window of the run: it decides the evaluated samples of every unit."""
    ws = cfg["window_sweep"]
    return max([cfg["window"]] + (list(ws["windows"]) if ws["enabled"] else []))
