"""``python -m benchmark identify``: identify any serial arm from a URDF and clip files, validate, write the URDF.

``python -m benchmark identify --urdf R.urdf --train a.csv b.csv --validate c.csv [--method ols wls lmi]
[--friction viscous_coulomb ...] [--cutoff-hz F] [--filter zero_phase|causal] [--gains G ...] [--rotor-inertia]
[--lock JOINT[=POS]] [--base-link L] [--tip-link L] [--repair] [--moving] [--json PATH] [--out identified.urdf]``

* Data: each file is one clip in the generic schema (:mod:`benchmark.data.generic`: CSV with a header, or Parquet;
  ``t``, ``q1..qn`` [rad], ``qd1..qdn`` [rad/s], ``tau1..taun`` [Nm] and/or ``i1..in`` [A] with ``--gains`` [Nm/A]).
  Optional ``qdd1..qdn`` [rad/s^2] columns are used as the acceleration instead of differentiating (the output
  says so, per file); optional ``tau_<name>1..n`` columns (e.g. ``tau_true``, a simulator's noise-free torque, or
  ``tau_des``, a vendor model) are scored as reference rows on the validation samples.
* Acceleration otherwise: :func:`benchmark.data.preprocess.acceleration`, Butterworth low-pass of the velocity at
  ``--cutoff-hz`` (default 2 Hz, order 2), zero-phase by default (offline identification may look ahead), then the
  difference with the real time stamps.
* Models: every (method, friction) pair of ``--method`` x ``--friction``; without ``--method`` the identification
  stage's variants (:data:`VARIANTS`). The **prior** row is the URDF's own model:
  its inertial parameters, its ``<dynamics damping friction>`` (viscous [Nm s/rad] + Coulomb [Nm]) and its rotor
  inertia, never fitted.
* Metrics on the validation samples, per joint: RMSE [Nm] and NRMS = 100 RMSE_j / RMS(tau_j) [%]; over all joints
  the relative error ``100 ||e||_F / ||tau||_F`` [%] (:func:`identification.identify.relative_error_pct`). With
  ``--moving`` the same on the moving samples alone (some ``|qd_j| > 4 sigma_j``, :mod:`benchmark.data.motion`).
* Unspecified limits: a URDF ``<limit>`` whose ``velocity`` or ``effort`` is 0 or absent (as CAD exports write)
  is read as unspecified, with one note per joint in the output. The data are not checked against it, and the
  base-parameter analysis draws its random states with the documented default scale instead
  (:meth:`identification.robot.RobotModel.state_bounds`: 2 rad/s, 10 rad/s^2, one turn). The identified models are
  those of the same URDF with finite limits.
* ``--out``: the identified URDF of the first LMI variant (identified inertias, friction in ``<dynamics>``, the
  original link and joint names; :meth:`identification.identify.IdentifiedModel.to_urdf`). OLS/WLS identify base
  parameters only and have no URDF.

Every bad input (missing or unreadable file, wrong columns, bad values, a URDF that is not a serial arm, a wrong
gain count, a cut-off past Nyquist, too few samples) is one line ``error: ...`` naming the file and field, exit
status 2; never a traceback.

The core lives in :mod:`benchmark.clip_identification` (shared with ``identify-ur10e`` and every dataset's
identification stage).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmark.clip_identification import (
    METHODS,
    IdentifyError,
    format_report,
    identify_samples,
    jsonable,
    load_clip,
    samples_of,
    variants_of,
)
from benchmark.data.preprocess import FILTERS
from benchmark.data.schema import Clip


# --- the command --------------------------------------------------------------------------------------------------
def _parse_locks(items: Sequence[str]) -> dict[str, float] | list[str] | None:
    if not items:
        return None
    locks: dict[str, float | None] = {}
    for it in items:
        name, _, val = it.partition("=")
        if not name:
            raise IdentifyError(f"--lock {it!r}: expected JOINT or JOINT=POSITION")
        try:
            locks[name] = float(val) if val else None
        except ValueError as exc:
            raise IdentifyError(f"--lock {it!r}: position {val!r} is not a number [rad or m]") from exc
    if all(v is None for v in locks.values()):
        return list(locks)
    if any(v is None for v in locks.values()):
        raise IdentifyError("--lock: give a position for every locked joint or for none (JOINT=POSITION)")
    return {k: float(v) for k, v in locks.items() if v is not None}


def build_parser() -> argparse.ArgumentParser:
    from identification.friction import FRICTION_ALIASES, FRICTION_MODELS

    ap = argparse.ArgumentParser(prog="python -m benchmark identify", description=__doc__.split("\n")[0])
    ap.add_argument("--urdf", required=True, help="the robot's URDF (its parameters are the prior row)")
    ap.add_argument("--train", nargs="+", required=True, metavar="FILE", help="identification clip files")
    ap.add_argument("--validate", nargs="+", required=True, metavar="FILE", help="validation clip files")
    ap.add_argument("--method", nargs="+", choices=METHODS, default=None,
                    help="method(s) (default: the identification stage's variants)")
    ap.add_argument("--friction", nargs="+", choices=sorted(FRICTION_MODELS) + sorted(FRICTION_ALIASES),
                    default=None, help="friction model(s) (default viscous_coulomb with --method)")
    ap.add_argument("--cutoff-hz", type=float, default=None,
                    help="acceleration filter cut-off [Hz] (default 2, benchmark.data.preprocess)")
    ap.add_argument("--filter", default="zero_phase", choices=FILTERS,
                    help="acceleration filter (default zero_phase)")
    ap.add_argument("--resample-hz", type=float, default=None, metavar="HZ",
                    help="resample every file to this rate [Hz] (below the files' own) after an anti-alias filter "
                         "(benchmark.data.preprocess.resample)")
    ap.add_argument("--gains", nargs="+", type=float, default=None, metavar="G",
                    help="drive gains [Nm/A], one per joint or one for all (files with current only)")
    ap.add_argument("--rotor-inertia", action="store_true", help="identify reflected rotor inertias too")
    ap.add_argument("--lock", action="append", default=[], metavar="JOINT[=POS]",
                    help="lock a joint of the URDF (non-revolute joints are locked anyway)")
    ap.add_argument("--base-link", default=None, help="first link of the arm's sub-chain")
    ap.add_argument("--tip-link", default=None, help="last link of the arm's sub-chain")
    ap.add_argument("--repair", action="store_true", help="drop bad rows (each one reported) instead of refusing")
    ap.add_argument("--moving", action="store_true", help="also score the moving samples alone")
    ap.add_argument("--json", default=None, help="write the results as JSON here")
    ap.add_argument("--out", default=None, help="write the identified URDF (first LMI variant) here")
    return ap


def robot_from_args(args: argparse.Namespace):
    """The robot of ``--urdf`` with ``--gains``, ``--lock``, ``--base-link``, ``--tip-link``."""
    from benchmark.data.generic import require_file
    from identification.urdf import from_urdf

    urdf = require_file(args.urdf, "URDF file")
    locks = _parse_locks(args.lock)
    robot = from_urdf(urdf, base_link=args.base_link, tip_link=args.tip_link, lock_joints=locks)
    if args.gains is not None:
        g = np.asarray(args.gains, float)
        if g.size == 1:
            g = np.full(robot.n, g[0])
        if g.size != robot.n:
            raise IdentifyError(f"--gains: {g.size} values given, {urdf} has {robot.describe_joints()} (give one "
                                "per joint, or one for all) [Nm/A]")
        if not np.all(np.isfinite(g) & (g > 0)):
            raise IdentifyError(f"--gains {args.gains}: every drive gain must be a finite number > 0 [Nm/A]")
        robot = replace(robot, drive_gain=g)
    return robot


def run_command(args: argparse.Namespace) -> dict:
    """The identify command on parsed arguments; raises on bad input (see :func:`cli_main`)."""
    robot = robot_from_args(args)
    cutoff = 2.0 if args.cutoff_hz is None else float(args.cutoff_hz)
    if not np.isfinite(cutoff) or cutoff <= 0:
        raise IdentifyError(f"--cutoff-hz {args.cutoff_hz}: expected a number > 0 [Hz]")
    variants = variants_of(args.method, args.friction)
    if args.out and not any(m == "lmi" for _, m, _ in variants):
        raise IdentifyError("--out needs an LMI variant (--method lmi): OLS and WLS identify base parameters only, "
                            "which make no URDF")
    gains_from = "--gains" if args.gains is None else None
    rate = getattr(args, "resample_hz", None)
    if rate is not None and not (np.isfinite(rate) and rate > 0):
        raise IdentifyError(f"--resample-hz {rate}: expected a rate > 0 [Hz]")

    def load(path: str) -> Clip:
        clip = load_clip(path, robot, args.repair, gains_from=gains_from)
        if rate is None:
            return clip
        from benchmark.data.preprocess import resample_clip

        try:
            clip = resample_clip(clip, rate)
        except ValueError as exc:
            raise IdentifyError(f"{path}: --resample-hz: {exc}") from exc
        print(f"{path}: resampled from {clip.meta.extra['resampled_from_hz']:.4g} Hz to {rate:g} Hz (anti-alias "
              "filtered)")
        return clip

    train = samples_of([load(p) for p in args.train], args.filter, cutoff, references=False)
    val = samples_of([load(p) for p in args.validate], args.filter, cutoff)
    for note in robot.notes:
        print(f"{args.urdf}: {note}")
    print(f"{robot.name}: {robot.n} joints ({', '.join(robot.joint_names)})"
          + (f", locked {dict(robot.locked_joints)}" if robot.locked_joints else ""))
    res = identify_samples(robot, train, val, variants, rotor_inertia=args.rotor_inertia, moving=args.moving)
    res["resample_hz"] = rate
    print(format_report(res))
    if args.out:
        label = next(lbl for lbl, m, _ in variants if m == "lmi")
        res["_models"][label].to_urdf(args.out)
        res["urdf"] = {"path": str(args.out), "model": label}
        print(f"identified URDF ({label}) written to {args.out}")
    if args.json:
        Path(args.json).write_text(json.dumps(jsonable(res), indent=2))
        print(f"results written to {args.json}")
    return res


def cli_main(argv: list[str] | None = None) -> int:
    """Entry point; exit status 0, or 2 with one ``error:`` line for bad input (argparse's own errors too)."""
    from benchmark.logs import configure_logging

    configure_logging()
    args = build_parser().parse_args(argv)
    from benchmark.cli_checks import check_writable_file

    try:  # output paths checked before any work (a missing or read-only folder)
        for opt in ("out", "json"):
            if getattr(args, opt, None):
                check_writable_file(Path(getattr(args, opt)), f"--{opt}")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        run_command(args)
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # BadInputError, IdentifyError, from_urdf's and identify's ValueErrors
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0
