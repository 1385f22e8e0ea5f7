"""The CURA6 cobot of the paper: its modified-DH table (Table I), drive constants (Eq. 2), assumed limits and
nominal inertias, and :func:`model_from_mdh`, which builds a Pinocchio model from any MDH table.

CURA6 nominal inertias are **assumptions** (the paper gives none): link masses and centres of mass chosen to be
plausible for a 5 kg-payload cobot with two 0.4 m links (compare the UR5: 20.6 kg arm, 0.425/0.392 m links), each link
modelled as a solid cylinder along the segment between its joint and the next. See :data:`CURA6_LINKS`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from identification.kinematics import mdh_placement
from identification.robot import Payload, RobotModel

# --- CURA6: paper Table I, modified DH (Craig): alpha_{i-1} [deg], a_{i-1} [m], d_i [m], theta offset [deg] -----------
CURA6_MDH = np.array(
    [
        [0.0, 0.0, 0.105, 0.0],
        [90.0, 0.0, 0.0, 90.0],
        [0.0, 0.4, 0.0, 0.0],
        [0.0, 0.4, 0.22, -90.0],
        [-90.0, 0.0, 0.2, 0.0],
        [-90.0, 0.0, 0.14, 0.0],
    ]
)

#: CURA6 nominal links (assumed): mass [kg], cylinder radius [m], COM as fraction of the way to the next joint
#: origin, extra COM offset [m] in the link frame. The last link's "next origin" is a 0.04 m flange along z6.
CURA6_LINKS = (
    dict(mass=4.0, radius=0.060, frac=0.5, offset=(0.0, 0.0, -0.02)),
    dict(mass=8.0, radius=0.055, frac=0.5, offset=(0.0, 0.0, 0.09)),
    dict(mass=3.5, radius=0.045, frac=0.5, offset=(0.0, 0.0, 0.02)),
    dict(mass=1.6, radius=0.040, frac=0.5, offset=(0.0, 0.0, 0.0)),
    dict(mass=1.6, radius=0.040, frac=0.5, offset=(0.0, 0.0, 0.0)),
    dict(mass=0.5, radius=0.040, frac=0.5, offset=(0.0, 0.0, 0.0)),
)

CURA6_MOTOR_CONSTANT = np.array([0.19, 0.19, 0.19, 0.11, 0.11, 0.11])  # K1 [Nm/A], paper Eq. (2)
CURA6_GEAR_RATIO = 100.0  # K2, paper Eq. (2)
CURA6_Q_LIMIT = np.deg2rad([360.0, 180.0, 160.0, 360.0, 360.0, 360.0])  # +- [rad] (assumed)
CURA6_QD_MAX = np.deg2rad([180.0, 180.0, 180.0, 225.0, 225.0, 225.0])  # [rad/s] (assumed)
CURA6_QDD_MAX = np.array([8.0, 8.0, 10.0, 15.0, 15.0, 15.0])  # [rad/s^2] (assumed)
CURA6_TAU_MAX = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])  # [Nm] (assumed: ~8 A / 2.5 A peak current)
CURA6_ROTOR_INERTIA = np.array([0.20, 0.20, 0.15, 0.05, 0.05, 0.05])  # reflected, [kg m^2] (assumed, not in model)
CURA6_FLANGE = 0.04  # m, flange plate beyond frame 6 along z6 (assumed)


def _cylinder_inertia(mass: float, radius: float, axis_vec: np.ndarray, length: float) -> np.ndarray:
    """Inertia about the COM of a solid cylinder whose axis is ``axis_vec`` (any length)."""
    i_axial = 0.5 * mass * radius**2
    i_perp = mass * (3 * radius**2 + length**2) / 12.0
    n = np.linalg.norm(axis_vec)
    u = axis_vec / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    return i_perp * np.eye(3) + (i_axial - i_perp) * np.outer(u, u)


def model_from_mdh(mdh: np.ndarray, links: Sequence[dict], name: str = "mdh_arm", degrees: bool = True,
                   flange: float = 0.0) -> pin.Model:
    """A Pinocchio model (revolute-z joints) from an ``(n, 4)`` MDH table ``[alpha_{i-1}, a_{i-1}, d_i, offset_i]``.

    Joint variable ``q_i`` is the DH angle minus the table's offset. ``links`` gives per-link ``mass`` [kg],
    ``radius`` [m], ``frac`` (COM along the segment to the next joint origin) and ``offset`` [m].
    """
    mdh = np.asarray(mdh, dtype=float)
    if mdh.ndim != 2 or mdh.shape[1] != 4:
        raise ValueError(f"MDH table must have shape (n, 4) = [alpha, a, d, theta_offset] per joint, got {mdh.shape}")
    if len(links) != mdh.shape[0]:
        raise ValueError(f"MDH table has {mdh.shape[0]} rows but {len(links)} link descriptions were given")
    ang = np.deg2rad if degrees else (lambda x: x)
    placements = [mdh_placement(ang(r[0]), r[1], r[2], ang(r[3])) for r in mdh]
    model = pin.Model()
    model.name = name
    parent = 0
    for i, pl in enumerate(placements):
        jid = model.addJoint(parent, pin.JointModelRZ(), pl, f"joint{i + 1}")
        # segment to the next joint origin, in this joint's frame
        nxt = placements[i + 1].translation if i + 1 < len(placements) else np.array([0.0, 0.0, flange])
        spec = links[i]
        com = spec["frac"] * nxt + np.asarray(spec.get("offset", (0.0, 0.0, 0.0)))
        i_c = _cylinder_inertia(spec["mass"], spec["radius"], nxt, float(np.linalg.norm(nxt)))
        model.appendBodyToJoint(jid, pin.Inertia(spec["mass"], com, i_c), pin.SE3.Identity())
        parent = jid
    return model


def cura6(payload: Payload | float | None = None) -> RobotModel:
    """The CURA6 cobot of the paper (Table I), nominal (assumed) inertias, optional payload at the flange."""
    model = model_from_mdh(CURA6_MDH, CURA6_LINKS, name="cura6", flange=CURA6_FLANGE)
    robot = RobotModel(
        name="cura6",
        model=model,
        q_min=-CURA6_Q_LIMIT.copy(),
        q_max=CURA6_Q_LIMIT.copy(),
        qd_max=CURA6_QD_MAX.copy(),
        qdd_max=CURA6_QDD_MAX.copy(),
        tau_max=CURA6_TAU_MAX.copy(),
        drive_gain=CURA6_MOTOR_CONSTANT * CURA6_GEAR_RATIO,
        rotor_inertia=CURA6_ROTOR_INERTIA.copy(),
        mdh=CURA6_MDH.copy(),
    )
    return robot.with_payload(payload) if payload is not None else robot
