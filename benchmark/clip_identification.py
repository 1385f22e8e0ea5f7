"""Identify any serial arm from clips: the one core of ``python -m benchmark identify``, ``identify-ur10e`` and the
identification stage of every dataset (:mod:`benchmark.stages.identification`).

* :func:`load_clip`: one clip in the generic schema for a robot, joint column groups (``qdd1..n``,
  ``tau_<name>1..n``) stacked; :func:`samples_of`: clips with their acceleration (given ``qdd`` columns, else the
  low-passed velocity differenced), concatenated into :class:`Samples`;
* :func:`identify_samples`: every variant (:data:`VARIANTS`, or ``method x friction``) identified on the training
  samples and scored with the URDF's own model (the prior row) and the reference torques on the validation samples
  (all, and the moving ones); :func:`format_report`: its tables.

Metrics per joint: RMSE [Nm] and NRMS = 100 RMSE_j / RMS(tau_j) [%]; over all joints the relative error
``100 ||e||_F / ||tau||_F`` [%] (:func:`identification.model.relative_error_pct`).
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from benchmark.data.schema import BadInputError, Clip
from identification.identify import METHODS as _SOLVERS

logger = logging.getLogger(__name__)

#: columns groups ``<prefix>1..n`` regrouped into one (T, n) array of ``clip.extra``; a partial group is an error

ACCEL_PREFIX = "qdd"
REFERENCE_PREFIX = "tau_"
METHODS = tuple(_SOLVERS)  # the identification methods (identification.identify.METHODS)
PRIOR_LABEL = "prior (URDF)"
#: the identification variants of the identify command and of every identification stage: (label, method, friction)
VARIANTS: tuple[tuple[str, str, str], ...] = (
    ("OLS + viscous/Coulomb", "ols", "viscous_coulomb"), ("WLS + viscous/Coulomb", "wls", "viscous_coulomb"),
    ("LMI (no friction)", "lmi", "none"), ("LMI + viscous/Coulomb", "lmi", "viscous_coulomb"),
    ("LMI + cubic", "lmi", "cubic"), ("LMI + Stribeck", "lmi", "stribeck"))
_NUMBERED = re.compile(r"^(.+?)(\d+)$")


class IdentifyError(ValueError):
    """A bad input of the identify command; the message names the file or option and the field."""


# --- loading ---------------------------------------------------------------------------------------------------------
def group_joint_columns(clip: Clip, n: int) -> Clip:
    """``clip`` with the per-column extras ``qdd1..qdn`` and ``tau_<name>1..n`` stacked into (T, n) arrays
    ``extra["qdd"]`` [rad/s^2] and ``extra["tau_<name>"]`` [Nm]; other extras are kept as they are.

    A group present only in part (``qdd1..qdd6`` of 7 joints) raises :class:`BadInputError` naming the file and the
    missing columns.
    """
    groups: dict[str, dict[int, str]] = {}
    for key, val in clip.extra.items():
        m = _NUMBERED.match(key)
        if m and np.ndim(val) == 1 and (m.group(1) == ACCEL_PREFIX or m.group(1).startswith(REFERENCE_PREFIX)):
            groups.setdefault(m.group(1), {})[int(m.group(2))] = key
    if not groups:
        return clip
    extra = dict(clip.extra)
    for prefix, cols in groups.items():
        want = set(range(1, n + 1))
        if set(cols) != want:
            missing = [f"{prefix}{j}" for j in sorted(want - set(cols))]
            beyond = [cols[j] for j in sorted(set(cols) - want)]
            raise BadInputError(f"{clip.meta.source}: column group {prefix}1..{prefix}{n} incomplete for the {n} "
                                f"joints of the robot: missing {missing}" + (f", beyond: {beyond}" if beyond else ""))
        extra[prefix] = np.column_stack([extra.pop(cols[j]) for j in range(1, n + 1)])
    return replace(clip, extra=extra)


def load_clip(path: str | Path, robot, repair: bool = False,
              meta=None, gains_from: str | None = None) -> Clip:
    """One clip in the generic schema for ``robot`` (:func:`benchmark.data.generic.load_table`), joint column
    groups stacked (:func:`group_joint_columns`); with ``repair`` every dropped row is logged (file, row, field).

    ``gains_from``: where drive gains would have come from (e.g. ``"--gains"``) when none were given; a file with
    current columns but no torque columns is then an error naming it (a silent gain of 1 Nm/A would be wrong).
    """
    from benchmark.data.generic import load_table

    clip, report = load_table(path, robot, repair=repair, meta=meta)
    if report.dropped_rows:
        logger.warning(str(report))
    if gains_from is not None and clip.current is not None and np.array_equal(clip.tau, clip.current):
        raise BadInputError(f"{path}: holds motor current (i1..i{robot.n}) but no torque columns (tau1..tau{robot.n})"
                            f", and no drive gains [Nm/A] were given ({gains_from}) to convert it")
    return group_joint_columns(clip, robot.n)


@dataclass
class Samples:
    """Clips concatenated (N, n): q [rad], qd [rad/s], qdd [rad/s^2], tau [Nm], reference torques [Nm]."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    references: dict[str, np.ndarray] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    #: per file: "qdd columns" (given) or the filter that differentiated the velocity
    acceleration: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.q.shape[0])


def acceleration_of(clip: Clip, filter: str = "zero_phase", cutoff_hz: float = 2.0) -> tuple[np.ndarray, str]:
    """``(qdd [rad/s^2], how)``: the clip's ``qdd`` columns when it has them, else the low-passed velocity
    differenced (:func:`benchmark.data.preprocess.acceleration`); ``how`` says which, for the output.

    ``ValueError`` naming the clip's file when the cut-off is not below its Nyquist frequency.
    """
    from benchmark.data.preprocess import FILTER_ORDER, acceleration

    if "qdd" in clip.extra:
        return np.asarray(clip.extra["qdd"], float), "qdd columns (given, not differentiated)"
    try:
        qdd = acceleration(clip.t, clip.qd, kind=filter, cutoff_hz=cutoff_hz)
    except ValueError as exc:
        raise IdentifyError(f"{clip.meta.source}: acceleration filter: {exc}") from exc
    return qdd, f"{filter} Butterworth order {FILTER_ORDER} at {cutoff_hz:g} Hz + difference"


def samples_of(clips: Sequence[Clip], filter: str = "zero_phase", cutoff_hz: float = 2.0,
               references: bool = True) -> Samples:
    """Acceleration per clip (:func:`acceleration_of`), then all clips concatenated; reference torques
    (``extra["tau_<name>"]``) are kept where every clip has them (none with ``references=False``: identification
    samples, whose references nothing scores, at 56 MB per million samples of seven joints)."""
    if not clips:
        raise IdentifyError("no clips given")
    accs = [acceleration_of(c, filter, cutoff_hz) for c in clips]
    refs = {}
    names = {k for k, v in clips[0].extra.items() if k.startswith(REFERENCE_PREFIX) and np.ndim(v) == 2}
    names = names if references else set()
    for k in sorted(names):
        if all(k in c.extra and np.shape(c.extra[k]) == np.shape(c.tau) for c in clips):
            refs[k] = np.concatenate([c.extra[k] for c in clips])
    return Samples(q=np.concatenate([c.q for c in clips]), qd=np.concatenate([c.qd for c in clips]),
                   qdd=np.concatenate([a for a, _ in accs]), tau=np.concatenate([c.tau for c in clips]),
                   references=refs, files=[Path(str(c.meta.source)).name for c in clips],
                   acceleration=[how for _, how in accs])


# --- metrics and models -------------------------------------------------------------------------------------------
def errors(pred: np.ndarray, tau: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """Per joint RMSE [Nm] and NRMS = 100 RMSE / RMS(tau) [%], and the relative error 100 ||e||_F / ||tau||_F [%]
    (optionally on the ``mask`` rows only)."""
    from identification.identify import relative_error_pct

    if mask is not None:
        pred, tau = pred[mask], tau[mask]
    rmse = np.sqrt(np.mean((pred - tau) ** 2, axis=0))
    rms = np.sqrt(np.mean(tau**2, axis=0))
    nrms = 100.0 * rmse / np.where(rms > 0, rms, np.nan)
    return {"rmse": rmse.tolist(), "nrms_pct": nrms.tolist(), "rel_pct": relative_error_pct(pred, tau)}


def prior_torque(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The URDF's own model [Nm] (N, n): rigid body + friction prior (viscous ``fv qd`` + Coulomb ``fc sgn(qd)``,
    the smooth sign of :mod:`identification.friction`) + reflected rotor inertia ``I_a qdd`` (URDF transmissions)."""
    from identification.friction import smooth_sign

    fp = robot.friction_prior
    return (robot.rnea(q, qd, qdd) + fp[:, 0] * qd + fp[:, 1] * smooth_sign(qd)
            + np.asarray(robot.rotor_inertia, float) * qdd)


def variants_of(methods: Sequence[str] | None, frictions: Sequence[str] | None) -> tuple[tuple[str, str, str], ...]:
    """``(label, method, friction)`` of every method x friction; the identification stage's variants when neither
    is given (a friction list alone applies to LMI)."""
    if not methods and not frictions:
        return VARIANTS
    ms = list(methods or ["lmi"])
    fs = list(frictions or ["viscous_coulomb"])
    return tuple((f"{m.upper()} + {f}", m, f) for m in ms for f in fs)


def identify_samples(robot, train: Samples, val: Samples, variants: Sequence[tuple[str, str, str]], *,
                     rotor_inertia: bool = False, moving: bool = True, reference_labels: dict[str, str] | None = None,
                     val_parts: dict[str, np.ndarray] | None = None, prior_label: str = PRIOR_LABEL) -> dict:
    """Identify every variant on ``train``, score it with the prior and the reference torques on ``val``.

    Returns ``{"n_train", "n_val", "files_train", "files_val", "acceleration_train", "acceleration_val",
    "rest_fraction", "models": {label: entry}, "_models": {label: IdentifiedModel}}``; each entry holds
    ``method``, ``friction``, ``all`` (and ``moving``) :func:`errors`, training residual RMS [Nm] and timing.
    ``val_parts`` (``{name: boolean row mask of val}``, several validation sets pooled in ``val``): each entry also
    holds ``parts``, the :func:`errors` of every set. ``prior_label``: the name of the prior row (the robot model's
    own parameters, never fitted).
    """
    from benchmark.data.motion import moving_mask
    from identification.identify import SampleCache, identify

    mask = moving_mask(val.qd) if moving else None
    res: dict = {"robot": robot.name, "n_joints": robot.n, "n_train": len(train), "n_val": len(val),
                 "files_train": train.files, "files_val": val.files, "acceleration_train": train.acceleration,
                 "acceleration_val": val.acceleration, "rotor_inertia": bool(rotor_inertia), "models": {}}
    if mask is not None:
        res["rest_fraction"] = float(1.0 - mask.mean())

    def entry(pred: np.ndarray, **kw) -> dict:
        out = {**kw, "all": errors(pred, val.tau)}
        if mask is not None and mask.any():
            out["moving"] = errors(pred, val.tau, mask)
        if val_parts:
            out["parts"] = {name: errors(pred, val.tau, m) for name, m in val_parts.items()}
        return out

    prior_rms = np.sqrt(np.mean((prior_torque(robot, train.q, train.qd, train.qdd) - train.tau) ** 2, axis=0))
    res["models"][prior_label] = entry(prior_torque(robot, val.q, val.qd, val.qdd), method="prior",
                                       friction="urdf", train_rms=prior_rms.tolist())
    models = {}
    cache = SampleCache()  # the variants share the normal equations of the training samples
    for label, method, fric in variants:
        t0 = time.perf_counter()
        try:
            model = identify(robot, train.q, train.qd, train.qdd, train.tau, method=method, friction=fric,
                             rotor_inertia=rotor_inertia, cache=cache)
        except ValueError as exc:  # e.g. too few samples: say which files
            raise IdentifyError(f"identification files {_files(train.files)}: {label}: {exc}") from exc
        e = entry(model.predict(val.q, val.qd, val.qdd), method=method, friction=fric,
                  train_rms=model.residual_rms.tolist(), time_s=time.perf_counter() - t0,
                  cond_base_regressor=float(model.info.get("cond_base_regressor", np.nan)))
        if model.theta is not None:
            e["masses_kg"] = model.standard_params()[::10].tolist()
            e["min_pseudo_inertia_eig"] = model.min_pseudo_inertia_eigs().tolist()
        masses = (", link masses [kg] " + " ".join(f"{x:.2f}" for x in e["masses_kg"])) if "masses_kg" in e else ""
        logger.info(f"  {label}: {model.base.rank} base parameters, cond(W_b) = {e['cond_base_regressor']:.3g}, "
                    "training residual RMS [Nm] " + " ".join(f"{x:.2f}" for x in model.residual_rms) + masses)
        res["models"][label] = e
        models[label] = model
    for key, ref in val.references.items():
        label = (reference_labels or {}).get(key, f"{key} (file columns)")
        res["models"][label] = entry(ref, method="reference", friction="-")
    res["_models"] = models
    return res


def _files(names: Sequence[str], most: int = 4) -> str:
    if len(names) <= most:
        return ", ".join(names)
    return f"{len(names)} files ({', '.join(names[:most - 1])}, ..., {names[-1]})"


def format_report(res: dict, title: str = "") -> str:
    """Validation tables (all samples, and moving samples where scored): per joint ``RMSE (NRMS %)`` and the
    relative error, one row per model, the prior first."""
    n = int(res["n_joints"])
    lines = [title] if title else []
    lines.append(f"identification: {res['n_train']} samples of {_files(res['files_train'])}; acceleration: "
                 + "; ".join(sorted(set(res["acceleration_train"]))))
    lines.append(f"validation: {res['n_val']} samples of {_files(res['files_val'])}; acceleration: "
                 + "; ".join(sorted(set(res["acceleration_val"])))
                 + (f"; {100 * res['rest_fraction']:.0f} % at rest" if "rest_fraction" in res else ""))
    width = max([24] + [len(k) + 1 for k in res["models"]])
    for subset in ("all", "moving"):
        rows = {k: e[subset] for k, e in res["models"].items() if subset in e}
        if not rows:
            continue
        head = "all samples" if subset == "all" else "moving samples only (some |qd_j| > 4 sigma_j)"
        lines.append(f"\nvalidation, {head}: RMSE [Nm] (NRMS = RMSE / RMS torque [%]) per joint; rel = 100 "
                     "||e||_F / ||tau||_F [%]")
        lines.append(f"{'model':<{width}}" + "".join(f"{'j' + str(j + 1):>15}" for j in range(n))
                     + f"{'sum RMSE':>10}{'rel %':>8}")
        for label, e in rows.items():
            cells = "".join(f"{a:>8.3f} ({b:>3.0f}%)" for a, b in zip(e["rmse"], e["nrms_pct"]))
            lines.append(f"{label:<{width}}{cells}{sum(e['rmse']):>10.3f}{e['rel_pct']:>8.2f}")
    parts = [p for e in res["models"].values() for p in e.get("parts", {})]
    if parts:
        names = list(dict.fromkeys(parts))
        lines.append("\nvalidation per set: rel = 100 ||e||_F / ||tau||_F [%]")
        lines.append(f"{'model':<{width}}" + "".join(f"{p[:22]:>24}" for p in names))
        for label, e in res["models"].items():
            if "parts" in e:
                lines.append(f"{label:<{width}}" + "".join(f"{e['parts'][p]['rel_pct']:>24.2f}" for p in names))
    return "\n".join(lines)


def jsonable(res: dict) -> dict:
    """``res`` without its private (``_``-prefixed) entries."""
    return {k: v for k, v in res.items() if not k.startswith("_")}
