"""The pieces of the dataset summaries printed by ``python -m benchmark twin`` and ``python -m benchmark ur10e``:
clip ranges, the noise floor (MAE of measured against noise-free torque [Nm]) and the residual of a classical model
identified once on all training clips (OLS on the base parameters of the nominal CURA6 with viscous + Coulomb
friction, zero-phase acceleration, payload unknown). The twin's own summary, with its calibration figures, is
:func:`benchmark.data.twin.twin_summary`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchmark.data.schema import Clip


def _fmt(v: np.ndarray, w: int = 7, p: int = 1) -> str:
    return " ".join(f"{x:{w}.{p}f}" for x in v)


def _rng(vals: list[float | None], unit: str) -> str:
    v = [x for x in vals if x is not None]
    if not v:
        return "unknown"
    return f"{min(v):.3g}-{max(v):.3g} {unit}" + (f" ({len(vals) - len(v)} unknown)" if len(v) < len(vals) else "")


def describe_clips(clips: Sequence[Clip], title: str) -> str:
    """Clips, samples, payload and speed ranges, sample time, per-joint max |tau| [Nm]."""
    if not clips:
        return f"{title}: no clips"
    n = sum(len(c) for c in clips)
    dts = np.concatenate([np.diff(c.t) for c in clips if len(c) > 1])
    tmax = np.max([np.abs(c.tau).max(axis=0) for c in clips], axis=0)
    return (f"{title}: {len(clips)} clips, {n} samples ({min(len(c) for c in clips)}-{max(len(c) for c in clips)} "
            f"per clip), payload {_rng([c.meta.payload_kg for c in clips], 'kg')}, speed "
            f"{_rng([c.meta.speed_pct for c in clips], '%')}, dt median {np.median(dts) * 1e3:.1f} ms "
            f"(range {dts.min() * 1e3:.1f}-{dts.max() * 1e3:.1f})\n"
            f"    max |tau| [Nm]: {_fmt(tmax)}")


def noise_floor(clips: Sequence[Clip]) -> np.ndarray:
    """MAE [Nm] of measured against noise-free torque per joint (twin clips: ``extra['tau_true']``)."""
    err = np.concatenate([np.abs(c.tau - c.extra["tau_true"]) for c in clips])
    return err.mean(axis=0)


def fit_classical(train: Sequence[Clip], robot=None, step: int = 4):
    """OLS on base parameters (+ viscous, Coulomb, offset) over ``train``; returns ``predict(clip) -> tau [Nm]``.

    Acceleration: zero-phase 2 Hz preprocessing (offline identification may look ahead); every ``step``-th
    training sample; the least squares are :func:`identification.identify.identify`'s (the one solver).
    ``robot`` defaults to the nominal CURA6 without payload (the payload is unknown to the model).
    """
    from benchmark.data.preprocess import prepare
    from identification.cura6 import cura6
    from identification.identify import identify

    robot = robot or cura6()
    preps = [prepare(c, filter="zero_phase") for c in train]
    sl = slice(0, None, step)
    cat = lambda name: np.concatenate([getattr(p, name)[sl] for p in preps])  # noqa: E731
    model = identify(robot, cat("q"), cat("qd"), cat("qdd"), cat("tau"), method="ols", friction="viscous_coulomb")

    def predict(c: Clip) -> np.ndarray:
        p = prepare(c, filter="zero_phase")
        return model.predict(p.q, p.qd, p.qdd)

    return predict


def classical_residual(train: Sequence[Clip], test: Sequence[Clip], robot=None, step: int = 4,
                       predict=None) -> tuple[np.ndarray, np.ndarray]:
    """Test residual ``(MAE [Nm], RMS [Nm])`` per joint of :func:`fit_classical` (or a given ``predict``)."""
    predict = predict or fit_classical(train, robot, step)
    err = np.concatenate([predict(c) - c.tau for c in test])
    return np.abs(err).mean(axis=0), np.sqrt((err**2).mean(axis=0))
