"""``python -m benchmark model``: the CURA6 model, its regressors and base parameters, printed from the code."""

from __future__ import annotations

import argparse

import numpy as np

from identification.base import base_parameters, random_states
from identification.cura6 import CURA6_MDH, cura6
from identification.regressor import observation_matrix, stack, torque_regressor


def model_text(payload_kg: float = 0.0) -> str:
    """A plain-text report of CURA6: MDH table, nominal (assumed) links, limits, gains, regressor facts."""
    robot = cura6(payload=payload_kg)
    lines = ["CURA6 (paper Table I, modified DH, Craig). Nominal inertias are ASSUMED (documented in robot.py).", ""]
    lines.append(" i  alpha_{i-1}[deg]  a_{i-1}[m]  d_i[m]  offset[deg] | mass[kg]  com[m] (link frame)")
    for j, row in enumerate(CURA6_MDH):
        ine = robot.model.inertias[j + 1]
        com = " ".join(f"{c:+.3f}" for c in ine.lever)
        lines.append(f" {j + 1}  {row[0]:16.0f}  {row[1]:10.3f}  {row[2]:6.3f}  {row[3]:11.0f} | "
                     f"{ine.mass:8.3f}  {com}")
    lines.append("")
    lines.append("limits per joint: q +-[rad] " + " ".join(f"{x:.2f}" for x in robot.q_max))
    lines.append("                  qd_max [rad/s] " + " ".join(f"{x:.2f}" for x in robot.qd_max))
    lines.append("                  qdd_max [rad/s^2] " + " ".join(f"{x:.1f}" for x in robot.qdd_max))
    lines.append("                  tau_max [Nm] " + " ".join(f"{x:.0f}" for x in robot.tau_max))
    lines.append("drive gain K1*K2 [Nm/A] " + " ".join(f"{x:.0f}" for x in robot.drive_gain))
    lines.append("reflected rotor inertia [kg m^2] (not in the rigid-body model; the twin's truth holds it) "
                 + " ".join(f"{x:.2f}" for x in robot.rotor_inertia))
    q, qd, qdd = random_states(robot, 2000, seed=0)
    y = torque_regressor(robot, q, qd, qdd)
    obs = observation_matrix(robot, q[:200], qd[:200], qdd[:200])
    err = np.abs(y @ robot.params() - robot.rnea(q, qd, qdd)).max()
    lines += ["", f"torque regressor: {y.shape[1]}x{y.shape[2]} per sample; max |Y theta - rnea| = {err:.2e} Nm",
              f"observation matrix (Eq. 11): {obs.shape[1]}x{obs.shape[2]} per sample, upper block-triangular"]
    for fr, label in (((), "inertial only"), (("fv", "fc"), "with viscous + Coulomb friction"),
                      (("fv", "fc", "fo", "ia"), "with friction, offset and rotor inertia")):
        bp = base_parameters(robot, friction=fr)
        w = stack(bp.reduce(torque_regressor(robot, q, qd, qdd, friction=fr)))
        cols = np.linalg.norm(w, axis=0)
        lines.append(f"base parameters ({label}): {bp.rank} of {len(bp.names)}; "
                     f"cond of column-normalised base regressor on random states {np.linalg.cond(w / cols):.3g}")
    bp = base_parameters(robot)
    lines += ["", "base parameters (inertial), from QR with column pivoting (rank tol 1e-8 x |R_11|):"]
    lines += [f"  b{k + 1:<2} = {name}" for k, name in enumerate(bp.base_names())]
    return "\n".join(lines)


def cli_main(argv: list[str] | None = None) -> int:
    from benchmark.logs import configure_logging

    configure_logging()
    ap = argparse.ArgumentParser(prog="python -m benchmark model", description=__doc__)
    ap.add_argument("--payload", type=float, default=0.0, help="payload at the flange [kg]")
    args = ap.parse_args(argv)
    print(model_text(args.payload))
    return 0
