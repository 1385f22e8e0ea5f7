"""Excitation design and the identification stage: one stage for every dataset.

The dataset provides its runs (:meth:`benchmark.datasets.base.Dataset.identification_runs`: the runs to identify on,
named validation sets, payload pairs); this stage identifies every variant of :data:`VARIANTS` on them with the core
of ``python -m benchmark identify`` (:func:`benchmark.clip_identification.identify_samples`: the URDF's own model as the
prior row, reference torque columns as reference rows), scores on the validation sets (all samples and the moving
ones), estimates the payload of each pair (:func:`identification.payload.identify_payload`) and writes
``identification.json``.
"""

from __future__ import annotations

import logging

import numpy as np

from benchmark.clip_identification import VARIANTS
from benchmark.data.store import config_hash
from benchmark.stages.results import ExcitationResults
from identification.files import atomic_write_json

logger = logging.getLogger(__name__)


def excitation_stage(ctx) -> ExcitationResults:
    """Optimise a Fourier excitation for the nominal model (CasADi + IPOPT); cached by its settings and code.

    Returns the summary for the report and the design (:class:`identification.excitation.ExcitationResult`), which
    goes to the identification stage."""
    from benchmark.cache import load_checked, save_checked
    from identification.excitation import ExcitationResult, optimise_excitation

    ex = ctx.cfg["excitation"]
    robot = ctx.robot
    key = {"ex": ex, "robot": robot.name, "code": ctx.code_version(("identification",))}
    path = ctx.out / "excitation" / f"excitation-{config_hash(key)}.json"
    res = None
    if ctx.resume:
        d = load_checked(path, key)
        if d is not None:
            res = ExcitationResult.from_dict(d)
            logger.info(f"excitation: cached {path.name}")
    if res is None:
        res = optimise_excitation(robot, harmonics=ex["harmonics"], period_s=ex["period_s"], n_grid=ex["n_grid"],
                                  starts=ex["starts"], seed=ex["seed"], criterion=ex["criterion"],
                                  max_iter=ex["max_iter"], time_limit_s=ex["time_limit_s"],
                                  n_random=ex["n_random"], rest=True)
        save_checked(path, key, res.to_dict())
    t = np.linspace(0.0, res.period_s, 400)
    q, qd, qdd = res.sample(t)
    d = res.to_dict()
    entry = {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(), "cond": float(d["cond"]),
             "cond_random": [float(c) for c in d.get("random_conds", [])], "cond_dense": float(d["cond_dense"]),
             "limits_dense": d.get("limits_dense"), "harmonics": ex["harmonics"],
             "criterion": ex["criterion"], "file": str(path.relative_to(ctx.out))}
    return ExcitationResults(entry=entry, design=res)


def identification_stage(ctx, excitation=None) -> dict:
    """Identify on the dataset's identification runs, validate on its validation sets, estimate the payload.

    ``ctx``: the :class:`~benchmark.stages.context.RunContext`; ``excitation``: the excitation stage's design (a
    simulator runs it), or None. Returns ``{"title", "text", "validation", "models", "payload"}``; the whole result
    (``raw``) goes to ``<out>/identification.json``."""
    from benchmark.clip_identification import format_report, jsonable

    runs = ctx.dataset.identification_runs(ctx.cfg, ctx.splits[ctx.base_variant], excitation)
    robot = ctx.robot
    res = identify_runs(robot, runs)
    lines = [runs.header, *runs.notes, format_report(res)]
    payload = {}
    for pair in runs.payload:
        est = payload_estimate(robot, pair, filter=runs.filter, cutoff_hz=runs.cutoff_hz,
                               rotor_inertia=runs.rotor_inertia)
        payload[pair.label] = est
        ref = "" if pair.known_kg is None else (f" ({pair.known_text} {pair.known_kg:g} kg, "
                                               f"{est['error_pct']:+.1f}%)")
        lines.append(f"payload, {pair.label}: {est['mass_kg']:.3f} +- {est['mass_se_kg']:.3f} kg{ref}, com "
                     f"[{', '.join(f'{x:.3f}' for x in est['com_m'])}] m in the last link's frame (point mass)")
    lines += list(runs.footer)
    text = "\n".join(lines)
    logger.info(text)
    validation = {k: {"rmse": e["all"]["rmse"], "rel_rmse_pct": e["all"]["nrms_pct"], "rel_pct": e["all"]["rel_pct"]}
                  for k, e in res["models"].items()}
    out = {"title": runs.title, "text": text, "validation": validation, "models": jsonable(res)["models"],
           "payload": payload}
    atomic_write_json(ctx.out / "identification.json", {**out, "raw": jsonable(res)})
    return out


def identify_runs(robot, runs, variants=VARIANTS) -> dict:
    """The identification chain on a dataset's :class:`~benchmark.datasets.base.IdentificationRuns`, shared by this
    stage and ``python -m benchmark identify-ur10e`` (:func:`benchmark.ur10e_identification.run`).

    Samples of the training runs and the validation sets (acceleration: ``runs.filter`` Butterworth at
    ``runs.cutoff_hz`` + difference), then the ``identify`` core
    (:func:`benchmark.clip_identification.identify_samples`) with every variant of ``variants``: the prior row, the
    reference rows, all and moving samples; several validation sets are pooled and also scored one by one. Returns
    the result of :func:`~benchmark.clip_identification.identify_samples`."""
    from benchmark.clip_identification import identify_samples, samples_of

    train = samples_of(runs.train, runs.filter, runs.cutoff_hz, references=False)
    val = samples_of([c for clips in runs.validation.values() for c in clips], runs.filter, runs.cutoff_hz)
    parts = None
    if len(runs.validation) > 1:  # the pooled samples are the sets one after the other
        bounds = np.cumsum([0] + [sum(len(c) for c in clips) for clips in runs.validation.values()])
        rows = np.arange(len(val))
        parts = {name: (rows >= a) & (rows < b) for name, a, b in zip(runs.validation, bounds[:-1], bounds[1:])}
    return identify_samples(robot, train, val, variants, rotor_inertia=runs.rotor_inertia, moving=True,
                            reference_labels=runs.reference_labels, val_parts=parts, prior_label=runs.prior_label)


def payload_estimate(robot, pair, *, filter: str = "zero_phase", cutoff_hz: float = 2.0,
                     rotor_inertia: bool = False) -> dict:
    """The payload estimate of one :class:`~benchmark.datasets.base.PayloadPair` (point mass, shared base
    parameters, viscous/Coulomb friction; acceleration ``filter`` Butterworth at ``cutoff_hz`` + difference), shared
    by this stage and ``python -m benchmark identify-ur10e`` (:func:`benchmark.ur10e_identification.payload_estimates`).
    Returns ``{"mass_kg", "mass_se_kg", "com_m", "com_se_m", "files"}``, with ``"known_kg"`` and ``"error_pct"``
    where the pair states its payload."""
    from benchmark.clip_identification import samples_of
    from identification.payload import identify_payload

    u = samples_of([pair.unloaded], filter, cutoff_hz, references=False)
    lo = samples_of([pair.loaded], filter, cutoff_hz, references=False)
    est = identify_payload(robot, (u.q, u.qd, u.qdd, u.tau), (lo.q, lo.qd, lo.qdd, lo.tau),
                           friction="viscous_coulomb", rotor_inertia=rotor_inertia)
    out = {"mass_kg": float(est.mass), "mass_se_kg": float(est.mass_se), "com_m": np.asarray(est.com).tolist(),
           "com_se_m": np.asarray(est.com_se).tolist(), "files": [u.files[0], lo.files[0]]}
    if pair.known_kg is not None:
        out["known_kg"] = float(pair.known_kg)
        out["error_pct"] = 100.0 * (est.mass / pair.known_kg - 1.0)
    return out
