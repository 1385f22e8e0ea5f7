"""UR10e identification chain on the real data (MEASURED, not simulated): identify, validate, payload.

``python -m benchmark identify-ur10e [--root DIR] [--gains all|drvGains|controller] [--filter zero_phase|causal]
[--json PATH] [--urdf PATH] [--no-payload]`` is the ``identify`` core (:mod:`benchmark.clip_identification`: the prior
row, per-joint RMSE and NRMS, the relative error) on the files below, plus the payload. :func:`run` is a thin caller
of the identification stage's chain (:func:`benchmark.stages.identification.identify_runs` and
:func:`~benchmark.stages.identification.payload_estimate`), which the UR10e dataset plugin's runs go through too.

* Data: ``<repo>/../shared/data/ur10e`` (or ``--root`` / ``$TORQUEBENCH_UR10E``), read by
  :func:`benchmark.data.ur10e.load_ur10e_csv_report` with ``repair=True``: corrupted and truncated rows are dropped
  and every dropped row is printed with its file, row and field (never used, never dropped silently).
* Identification: every *unloaded* excitation run of ``identification_data/`` (runs with a payload, or with an
  unknown one, are left out: ``load_2600``, ``20_01_31-load``, ``...Load``), all samples concatenated.
* Validation: ``validation_data/ur-20_01_17-ptp_10_points.csv``, a point-to-point trajectory never used for fitting.
* Torque = drive gain x motor current. Both gain sets of PROVENANCE.md (``drvGains`` and ``controller``, the
  controller's own ``tau_des / i_des``, see :mod:`benchmark.data.ur10e`) are used: one validation table per set
  (identification redone with that set; ``--gains`` picks one), and the payload is estimated with each.
* Velocity: the logged feedback velocity, unfiltered. Acceleration: :func:`benchmark.data.preprocess.acceleration`,
  2nd-order Butterworth low-pass of the velocity at 2 Hz on a uniform grid at the median 10 ms step, run
  forward-backward (``zero_phase``, default here: identification is offline, causality does not matter), then
  central difference with the real time stamps (the paper's preprocessing).
* Models: rigid body from ``ur10e.urdf`` kinematics, reflected rotor inertia columns (``tau_des`` holds rotor
  inertia too), friction per :mod:`identification.friction`; LMI prior = the URDF's nominal inertias, zero friction,
  zero rotor inertia.
* Metrics per joint on validation: RMSE [Nm] and relative error ``RMSE / RMS(measured torque)`` [%]; also over the
  moving samples alone (some ``|qd_j| > 4 sigma_j``, the one definition of :mod:`benchmark.data.motion`, with the
  velocity-noise std ``sigma_j`` estimated from the validation run), since ~27 % of the trajectory is at rest with
  static holding torques no rigid-body model predicts. The vendor's ``tau_des`` (factory model, rigid body +
  rotor, no friction) is scored on the same samples.
* Payload: :func:`identification.payload.identify_payload` (point mass, shared base parameters) on the
  ``ur-20_02_19_14harm50sec`` / ``...Load`` pair (stated 2.805 kg), with each gain set; the ``15harm50sec`` pair is
  a cross-check. The centre of mass is in the wrist-3 (last joint) frame.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from benchmark.clip_identification import VARIANTS
from benchmark.data.preprocess import FILTERS
from benchmark.data.schema import Clip
from benchmark.data.ur10e import GAIN_SETS, default_root, load_ur10e_csv_report, payload_of, require_root
from benchmark.datasets.base import IdentificationRuns, PayloadPair
from identification.urdf import from_urdf

logger = logging.getLogger(__name__)

VALIDATION_FILE = "validation_data/ur-20_01_17-ptp_10_points.csv"
PAYLOAD_PAIR = ("identification_data/ur-20_02_19_14harm50sec.csv",
                "identification_data/ur-20_02_19_14harm50secLoad.csv")
#: cross-check pair (same payload; its loaded file holds corrupted rows and a truncated last line, repaired)
PAYLOAD_PAIR_CHECK = ("identification_data/ur-20_02_19_15harm50sec.csv",
                      "identification_data/ur-20_02_19_15harm50secLoad.csv")
STATED_PAYLOAD_KG = 2.805
#: the acceleration filter's cut-off [Hz] (the paper's preprocessing)
CUTOFF_HZ = 2.0



def load_clips(paths: list[Path], gains: np.ndarray) -> list[Clip]:
    """The recordings, repaired (every dropped row reported as a warning), torque = ``gains`` [Nm/A] x current."""
    out = []
    for p in paths:
        clip, report = load_ur10e_csv_report(p, repair=True, gains=gains)
        if report.dropped_rows:
            logger.warning(str(report))
        out.append(clip)
    return out


def load_samples(paths: list[Path], gains: np.ndarray, filter: str = "zero_phase"):
    """The recordings' samples, acceleration per file (``filter`` Butterworth at 2 Hz + difference), concatenated
    (:class:`benchmark.clip_identification.Samples`)."""
    from benchmark.clip_identification import samples_of

    return samples_of(load_clips(paths, gains), filter, references=False)


def identification_files(root: Path) -> list[Path]:
    """Unloaded excitation runs of ``identification_data/`` (known payload 0 kg)."""
    files = sorted((root / "identification_data").glob("*.csv"))
    return [f for f in files if payload_of(f.name) == 0.0]


def run(root: Path | None = None, gains: str = "drvGains", filter: str = "zero_phase",
        variants: tuple[tuple[str, str, str], ...] = VARIANTS, files: list[Path] | None = None,
        payload: bool = True, payload_crosscheck: bool = True) -> dict:
    """The whole chain on the UR10e files with one gain set, a thin caller of the identification stage's chain
    (:func:`benchmark.stages.identification.identify_runs`: prior row, every variant, the vendor's ``tau_des``, all
    and moving samples) on the unloaded runs (or ``files``) against the point-to-point run, then the payload
    estimates with each gain set (:func:`payload_estimates`). Returns that result (``"_models"``: the identified
    models) and logs the report."""
    from benchmark.clip_identification import format_report
    from benchmark.stages.identification import identify_runs

    root = require_root(root if root else default_root())
    g = GAIN_SETS[gains]
    robot = from_urdf(root / "ur10e.urdf", drive_gain=g, name="ur10e")
    files = files if files is not None else identification_files(root)
    t0 = time.perf_counter()
    runs = IdentificationRuns(
        title="UR10e identification (MEASURED)", train=load_clips(files, g),
        validation={"point-to-point": load_clips([root / VALIDATION_FILE], g)}, header="", cutoff_hz=CUTOFF_HZ,
        filter=filter, rotor_inertia=True, reference_labels={"tau_des": "vendor tau_des"})
    logger.info(f"UR10e identification (MEASURED data, torque = {gains} x current, acceleration: {filter} 2 Hz "
                f"Butterworth + difference): {len(files)} unloaded runs, {sum(len(c) for c in runs.train)} samples")
    res = identify_runs(robot, runs, variants)
    res["gains"], res["filter"] = gains, filter
    title = f"\nvalidation on {Path(VALIDATION_FILE).name} (MEASURED UR10e, gains {gains})"
    logger.info(format_report(res, title=title))
    if payload:
        res["payload"] = payload_estimates(root, filter)
        if payload_crosscheck:
            res["payload_crosscheck"] = payload_estimates(root, filter, pair=PAYLOAD_PAIR_CHECK)
    res["time_s"] = time.perf_counter() - t0
    return res


def payload_estimates(root: Path, filter: str = "zero_phase",
                      pair: tuple[str, str] = PAYLOAD_PAIR) -> dict:
    """Payload from an unloaded/loaded pair (default the 14-harmonic one), once per gain set, with the
    identification stage's estimate (:func:`benchmark.stages.identification.payload_estimate`)."""
    from benchmark.stages.identification import payload_estimate

    out = {}
    for name, g in GAIN_SETS.items():
        robot = from_urdf(root / "ur10e.urdf", drive_gain=g, name="ur10e")
        unloaded, loaded = load_clips([root / pair[0], root / pair[1]], g)
        est = payload_estimate(robot, PayloadPair(name, unloaded, loaded, STATED_PAYLOAD_KG), filter=filter,
                               cutoff_hz=CUTOFF_HZ, rotor_inertia=True)
        out[name] = {**{k: est[k] for k in ("mass_kg", "mass_se_kg", "com_m", "com_se_m", "error_pct")},
                     "gains": np.asarray(g).tolist()}
        logger.info(f"payload ({Path(pair[1]).stem} vs unloaded, gains {name}): m = {est['mass_kg']:.3f} +- "
                    f"{est['mass_se_kg']:.3f} kg (stated {STATED_PAYLOAD_KG} kg, {est['error_pct']:+.1f}%), "
                    f"com = [{', '.join(f'{x:.3f}' for x in est['com_m'])}] +- "
                    f"[{', '.join(f'{x:.3f}' for x in est['com_se_m'])}] m in the wrist-3 frame (point mass)")
    return out


def cli_main(argv: list[str] | None = None) -> int:
    """``python -m benchmark identify-ur10e``: the ``identify`` command (:mod:`benchmark.identify_cli`) on the UR10e
    files -- the unloaded identification runs, the point-to-point validation run, ``ur10e.urdf`` -- with reflected
    rotor inertia, the moving-samples table and the vendor's ``tau_des`` as a reference row, once per gain set; then
    the payload estimates. Exit status 2 with one ``error:`` line for a missing folder or bad input."""
    from benchmark.logs import configure_logging

    configure_logging()
    from benchmark.clip_identification import jsonable

    ap = argparse.ArgumentParser(prog="python -m benchmark identify-ur10e", description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None,
                    help="dataset folder (default $TORQUEBENCH_UR10E or <repo>/../shared/data/ur10e)")
    ap.add_argument("--gains", default="all", choices=["all", *sorted(GAIN_SETS)],
                    help="gain set(s) of the validation table (default: one table per set)")
    ap.add_argument("--filter", default="zero_phase", choices=FILTERS,
                    help="acceleration filter (benchmark.data.preprocess)")
    ap.add_argument("--json", default=None, help="write the results as JSON here")
    ap.add_argument("--urdf", default=None,
                    help="write the LMI + viscous/Coulomb standard parameters (first gain set) as URDF here")
    ap.add_argument("--no-payload", action="store_true", help="skip the payload estimate")
    args = ap.parse_args(argv)
    root = Path(args.root) if args.root else default_root()
    gain_sets = list(GAIN_SETS) if args.gains == "all" else [args.gains]
    t0 = time.perf_counter()
    out: dict = {}
    try:
        require_root(root)
        for k, gs in enumerate(gain_sets):
            last = k == len(gain_sets) - 1
            out[gs] = run(root, gs, args.filter, payload=last and not args.no_payload)
    except (FileNotFoundError, ValueError) as exc:  # BadInputError is a ValueError
        print(f"error: {exc}")
        return 2
    if args.urdf:
        out[gain_sets[0]]["_models"]["LMI + viscous/Coulomb"].to_urdf(args.urdf)
        print(f"identified URDF ({gain_sets[0]} gains) written to {args.urdf}")
    if args.json:
        Path(args.json).write_text(json.dumps({gs: jsonable(r) for gs, r in out.items()}, indent=2))
        print(f"results written to {args.json}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0
