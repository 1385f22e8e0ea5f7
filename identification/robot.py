"""Robot models: CURA6 from its modified-DH table (paper Table I), any serial arm from a URDF, payloads, limits,
drive gains, and URDF export.

Every model is a :class:`RobotModel`: a Pinocchio ``Model`` plus the facts Pinocchio does not hold (acceleration
limits, drive gains, reflected rotor inertia, payload). This module is the one place for those facts.

CURA6 nominal inertias are **assumptions** (the paper gives none): link masses and centres of mass chosen to be
plausible for a 5 kg-payload cobot with two 0.4 m links (compare the UR5: 20.6 kg arm, 0.425/0.392 m links), each link
modelled as a solid cylinder along the segment between its joint and the next. See :data:`CURA6_LINKS`.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from identification.parameters import model_params, set_model_params

GRAVITY = 9.81  # m/s^2, along -z of the base frame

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

DEFAULT_QDD_MAX = 10.0  # rad/s^2, used for URDF arms (URDF holds no acceleration limit)


@dataclass(frozen=True)
class Payload:
    """A solid box at the flange. ``com`` [m] in the last joint frame, ``size`` [m] box edge lengths."""

    mass: float  # kg
    com: tuple[float, float, float] = (0.0, 0.0, 0.06)
    size: tuple[float, float, float] = (0.08, 0.08, 0.08)

    def inertia(self) -> pin.Inertia:
        """Pinocchio inertia of the box, expressed in the last joint frame."""
        if self.mass < 0:
            raise ValueError(f"payload mass must be >= 0 kg, got {self.mass}")
        a, b, c = self.size
        i_c = self.mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        return pin.Inertia(self.mass, np.asarray(self.com, float), i_c)


@dataclass(frozen=True)
class RobotModel:
    """A serial revolute arm: Pinocchio model + limits + drive facts. Arrays are per joint, joint 1 first."""

    name: str
    model: pin.Model
    q_min: np.ndarray  # rad
    q_max: np.ndarray  # rad
    qd_max: np.ndarray  # rad/s
    qdd_max: np.ndarray  # rad/s^2
    tau_max: np.ndarray  # Nm
    drive_gain: np.ndarray  # Nm of joint torque per A of motor current (K1*K2 for CURA6)
    rotor_inertia: np.ndarray  # reflected rotor inertia [kg m^2], NOT included in ``model``
    payload: Payload | None = None
    mdh: np.ndarray | None = field(default=None, repr=False)  # the MDH table the model was built from, if any

    @property
    def n(self) -> int:
        """Number of joints (= bodies)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    # --- parameters ---------------------------------------------------------------------------------------------
    def params(self) -> np.ndarray:
        """Standard inertial parameters ``(10 n,)`` including the payload, in the documented order."""
        return model_params(self.model)

    def with_params(self, theta: np.ndarray, name: str | None = None) -> RobotModel:
        """Same kinematics and limits, inertias replaced by ``theta`` (first 10 n entries)."""
        return replace(self, model=set_model_params(self.model, theta), name=name or self.name)

    def with_payload(self, payload: Payload | float | None) -> RobotModel:
        """A copy with ``payload`` (a :class:`Payload` or a mass in kg) added to the last body.

        The payload of ``self`` (if any) is replaced, not added to.
        """
        if isinstance(payload, (int, float)):
            payload = Payload(mass=float(payload))
        model = self.model.copy()
        last = model.njoints - 1
        if self.payload is not None and self.payload.mass > 0:
            model.inertias[last] = _subtract_inertia(model.inertias[last], self.payload.inertia())
        if payload is not None and payload.mass > 0:
            model.inertias[last] = model.inertias[last] + payload.inertia()
        return replace(self, model=model, payload=payload)

    # --- dynamics ----------------------------------------------------------------------------------------------
    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Rigid-body inverse dynamics [Nm]; accepts one sample ``(n,)`` or a batch ``(N, n)``."""
        q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
        data = self.model.createData()
        if q.ndim == 1:
            return pin.rnea(self.model, data, q, qd, qdd).copy()
        out = np.empty_like(q)
        for k in range(q.shape[0]):
            out[k] = pin.rnea(self.model, data, q[k], qd[k], qdd[k])
        return out

    def flange_pose(self, q: np.ndarray) -> pin.SE3:
        """Pose of the last joint frame in the base frame."""
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMi[self.model.njoints - 1].copy()

    def check_limits(self, q: np.ndarray, qd: np.ndarray | None = None, qdd: np.ndarray | None = None,
                     tol: float = 1e-9) -> None:
        """Raise ``ValueError`` naming the first sample and joint past a position/velocity/acceleration limit."""
        checks = [("position", q, self.q_min, self.q_max)]
        if qd is not None:
            checks.append(("velocity", qd, -self.qd_max, self.qd_max))
        if qdd is not None:
            checks.append(("acceleration", qdd, -self.qdd_max, self.qdd_max))
        for what, x, lo, hi in checks:
            x = np.atleast_2d(x)
            bad = np.argwhere((x < lo - tol) | (x > hi + tol))
            if bad.size:
                k, j = bad[0]
                raise ValueError(
                    f"{self.name}: joint {j + 1} {what} {x[k, j]:.4g} at sample {k} "
                    f"is outside [{lo[j]:.4g}, {hi[j]:.4g}]"
                )

    # --- export ------------------------------------------------------------------------------------------------
    def to_urdf(self, path: str | os.PathLike | None = None) -> str:
        """URDF text of this model (current inertias, payload merged into the last link); written if ``path``."""
        text = model_to_urdf(self.model, self.name, self.q_min, self.q_max, self.qd_max, self.tau_max)
        if path is not None:
            Path(path).write_text(text)
        return text


def _subtract_inertia(total: pin.Inertia, part: pin.Inertia) -> pin.Inertia:
    from identification.parameters import inertia_to_params, params_to_inertia

    return params_to_inertia(inertia_to_params(total) - inertia_to_params(part))


# --- building from an MDH table ------------------------------------------------------------------------------------
def mdh_placement(alpha: float, a: float, d: float, theta_offset: float) -> pin.SE3:
    """Craig's modified DH transform ``RotX(alpha) TransX(a) RotZ(theta_offset) TransZ(d)`` (angles in rad)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ct, st = math.cos(theta_offset), math.sin(theta_offset)
    rz = np.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1]])
    p = np.array([a, 0.0, 0.0]) + rx @ np.array([0.0, 0.0, d])
    return pin.SE3(rx @ rz, p)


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


# --- URDF ----------------------------------------------------------------------------------------------------------
def _check_serial_revolute(model: pin.Model, source: str) -> None:
    for j in range(1, model.njoints):
        if model.parents[j] != j - 1:
            raise ValueError(f"{source}: joint {model.names[j]!r} is not a serial chain (parent {model.parents[j]})")
        short = model.joints[j].shortname()
        if short not in ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"):
            raise ValueError(f"{source}: joint {model.names[j]!r} is {short}; only revolute joints are supported")


def from_urdf(path: str | os.PathLike, drive_gain: Sequence[float] | None = None, name: str | None = None,
              qdd_max: Sequence[float] | float = DEFAULT_QDD_MAX,
              rotor_inertia: Sequence[float] | None = None) -> RobotModel:
    """Any serial revolute arm from a URDF. Limits come from the URDF's ``<limit>`` tags.

    ``drive_gain`` [Nm/A] converts motor current to joint torque (defaults to 1: the data holds torque).
    Raises ``FileNotFoundError`` or ``ValueError`` naming the file when it is missing or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        ET.parse(path)
    except ET.ParseError as exc:
        raise ValueError(f"{path}: malformed URDF (XML error: {exc})") from exc
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise ValueError(f"{path}: Pinocchio could not build a model from this URDF: {exc}") from exc
    if model.nv == 0:
        raise ValueError(f"{path}: URDF has no movable joint")
    _check_serial_revolute(model, str(path))
    n = model.nv
    gain = np.ones(n) if drive_gain is None else np.asarray(drive_gain, dtype=float)
    if gain.shape != (n,):
        raise ValueError(f"drive_gain must have {n} entries for {path}, got {gain.shape}")
    qdd = np.broadcast_to(np.asarray(qdd_max, dtype=float), (n,)).copy()
    rotor = np.zeros(n) if rotor_inertia is None else np.asarray(rotor_inertia, dtype=float)
    return RobotModel(
        name=name or (model.name or path.stem),
        model=model,
        q_min=np.asarray(model.lowerPositionLimit, dtype=float).copy(),
        q_max=np.asarray(model.upperPositionLimit, dtype=float).copy(),
        qd_max=np.asarray(model.velocityLimit, dtype=float).copy(),
        qdd_max=qdd,
        tau_max=np.asarray(model.effortLimit, dtype=float).copy(),
        drive_gain=gain,
        rotor_inertia=rotor,
    )


def _fmt(v: Sequence[float]) -> str:
    return " ".join(f"{x:.17g}" for x in v)


def joint_axis(model: pin.Model, j: int) -> np.ndarray:
    """Unit axis (in the joint frame) of revolute joint ``j`` (1-based Pinocchio index)."""
    jm = model.joints[j]
    short = jm.shortname()
    if short == "JointModelRX":
        return np.array([1.0, 0.0, 0.0])
    if short == "JointModelRY":
        return np.array([0.0, 1.0, 0.0])
    if short == "JointModelRZ":
        return np.array([0.0, 0.0, 1.0])
    if short == "JointModelRevoluteUnaligned":
        return np.asarray(jm.extract().axis, dtype=float).copy()
    raise ValueError(f"joint {model.names[j]!r} ({short}) is not a revolute joint")


def model_to_urdf(model: pin.Model, name: str, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray,
                  tau_max: np.ndarray) -> str:
    """URDF text for a serial revolute Pinocchio model; inertias written about each body's COM."""
    _check_serial_revolute(model, name)
    robot = ET.Element("robot", name=name)
    ET.SubElement(robot, "link", name="base_link")
    parent = "base_link"
    for j in range(1, model.njoints):
        child = f"link{j}"
        link = ET.SubElement(robot, "link", name=child)
        inertia = model.inertias[j]
        inert = ET.SubElement(link, "inertial")
        ET.SubElement(inert, "origin", xyz=_fmt(inertia.lever), rpy="0 0 0")
        ET.SubElement(inert, "mass", value=f"{inertia.mass:.17g}")
        ic = np.asarray(inertia.inertia)
        ET.SubElement(inert, "inertia", ixx=f"{ic[0, 0]:.17g}", ixy=f"{ic[0, 1]:.17g}", ixz=f"{ic[0, 2]:.17g}",
                      iyy=f"{ic[1, 1]:.17g}", iyz=f"{ic[1, 2]:.17g}", izz=f"{ic[2, 2]:.17g}")
        joint = ET.SubElement(robot, "joint", name=model.names[j], type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        pl = model.jointPlacements[j]
        ET.SubElement(joint, "origin", xyz=_fmt(pl.translation), rpy=_fmt(pin.rpy.matrixToRpy(pl.rotation)))
        ET.SubElement(joint, "axis", xyz=_fmt(joint_axis(model, j)))
        ET.SubElement(joint, "limit", lower=f"{q_min[j - 1]:.17g}", upper=f"{q_max[j - 1]:.17g}",
                      velocity=f"{qd_max[j - 1]:.17g}", effort=f"{tau_max[j - 1]:.17g}")
        parent = child
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
