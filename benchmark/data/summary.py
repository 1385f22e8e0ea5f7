"""Dataset summaries printed by ``python -m benchmark twin`` and ``python -m benchmark ur10e``.

The twin's summary also holds its calibration figures: per set the per-joint maximum |torque| [Nm] against the
paper's implied maxima, the noise floor (MAE of measured against noise-free torque [Nm]) and the residual of a
classical model identified once on all training clips (OLS on the base parameters of the nominal CURA6 with
viscous + Coulomb friction, zero-phase acceleration, payload unknown), as % of each joint's maximum torque.
"""

from __future__ import annotations

import time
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
    from identification.identify import identify
    from identification.robot import cura6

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


def twin_summary(clips: Sequence[Clip], config=None) -> str:
    """Per-split summary of a twin dataset (clearly labelled SIMULATED)."""
    from benchmark.data.splits import SETS, paper_split
    from benchmark.data.twin import NOISE_STD_NM, PAPER_MAXIMA, TwinConfig, parameter_deviation, true_plant

    config = config or TwinConfig()
    lines = ["=" * 100, "CURA6 TWIN -- SIMULATED DATA (not the real CURA6 dataset); every figure below is simulated",
             "=" * 100]
    dev = parameter_deviation(true_plant(config))
    lines.append("true vs nominal parameters: mass ratio " + _fmt(dev["mass_ratio"], 6, 3) + "; COM shift [m] "
                 + _fmt(dev["com_shift_m"], 6, 3) + "; inertia ratio " + _fmt(dev["inertia_ratio"], 6, 3)
                 + "; rotor ratio " + _fmt(dev["rotor_ratio"], 6, 3))
    lines.append(f"current noise x{config.noise_scale:g}: std at rest [Nm] "
                 + _fmt(NOISE_STD_NM * config.noise_scale, 6, 3) + "  (UR10e-calibrated, scaled by K1 K2)")
    for role in ("train", "test"):
        lines.append(describe_clips([c for c in clips if c.meta.role == role], f"all {role}"))
    lines.append("")
    t0 = time.perf_counter()
    predict = fit_classical([c for c in clips if c.meta.role == "train"], step=16)
    t_fit = time.perf_counter() - t0
    n = clips[0].q.shape[1]
    lines.append("joint:                              " + " ".join(f"{'j' + str(j + 1):>7}" for j in range(n)))
    for name in SETS:
        try:
            sp = paper_split(clips, name, n_train=min(15, _count(clips, name, "train")),
                             n_test=min(15, _count(clips, name, "test")))
        except ValueError as exc:
            lines.append(f"{name}: {exc}")
            continue
        picked = [c for c in clips if c.meta.name in set(sp.picked_train) and c.meta.role == "train"]
        both = picked + sp.test
        lines.append(f"--- {name} [{sp.rule}] ---")
        lines.append(describe_clips(picked, "  train (15 picked)"))
        lines.append(describe_clips(sp.test, "  test"))
        tmax = np.max([np.abs(c.tau).max(axis=0) for c in both], axis=0)
        paper = PAPER_MAXIMA[name]
        lines.append("  max |tau| twin [Nm]                " + _fmt(tmax))
        lines.append("  max |tau| paper [Nm]               " + _fmt(paper))
        lines.append("  gap twin - paper [Nm]              " + _fmt(tmax - paper))
        if all("tau_true" in c.extra for c in both):
            lines.append("  noise floor MAE [Nm]               " + _fmt(noise_floor(sp.test), 7, 3))
        mae, rms = classical_residual(picked, sp.test, predict=predict)
        lines.append("  classical residual MAE [Nm]        " + _fmt(mae, 7, 2))
        lines.append("  classical residual MAE [% of max]  " + _fmt(100 * mae / tmax))
        lines.append("  classical residual RMS [% of max]  " + _fmt(100 * rms / tmax))
    lines.append("(classical = OLS on the base parameters of the nominal CURA6 + viscous/Coulomb friction, identified"
                 " once on all training clips (every 16th sample, mixed payloads, payload unknown, zero-phase"
                 f" acceleration; {t_fit:.1f} s), evaluated on each set's test clips)")
    lines.append("Where the twin stays below the paper's maxima (joint 1: no gravity load; joint 3: its gravity torque"
                 " is below joint 2's on this arm), the physics is kept plausible and the gap is printed instead.")
    return "\n".join(lines)


def _count(clips: Sequence[Clip], name: str, role: str) -> int:
    from benchmark.data.splits import in_set

    return sum(1 for c in clips if c.meta.role == role and in_set(c, name))
