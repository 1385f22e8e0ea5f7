"""Robot models: CURA6 from its modified-DH table (paper Table I), any serial arm from a URDF, payloads, limits,
drive gains, and URDF export.

Every model is a :class:`RobotModel`: a Pinocchio ``Model`` plus the facts Pinocchio does not hold (acceleration
limits, drive gains, reflected rotor inertia, friction prior, payload, link names, geometry boxes). This module is
the one place for those facts.

CURA6 nominal inertias are **assumptions** (the paper gives none): link masses and centres of mass chosen to be
plausible for a 5 kg-payload cobot with two 0.4 m links (compare the UR5: 20.6 kg arm, 0.425/0.392 m links), each link
modelled as a solid cylinder along the segment between its joint and the next. See :data:`CURA6_LINKS`.

**URDF tags read by** :func:`from_urdf` (and written back by :meth:`RobotModel.to_urdf`):

* ``<link><inertial>`` (mass, COM, inertia; links joined by fixed or locked joints are merged into the moving body
  that carries them, as Pinocchio does); ``<joint>`` ``<origin>``, ``<axis>``, ``<limit lower upper velocity
  effort>``; joint types ``revolute`` and ``continuous`` (read as revolute without position limits, ``q_min = -inf``)
  are the arm's joints, every other movable type (``prismatic``, ``floating``, ``planar``) and every ``<mimic>`` joint
  is locked (see below).
* ``<joint><dynamics damping=".." friction="..">``: the friction prior, viscous ``fv`` [Nm s/rad] = ``damping`` and
  Coulomb ``fc`` [Nm] = ``friction`` (:attr:`RobotModel.viscous`, :attr:`RobotModel.coulomb`). The extra
  attributes ``friction_model``, ``friction_coefficients``, ``friction_velocity_range``, ``friction_stribeck`` and
  ``friction_coulomb_eps`` on the same tag (ignored by other URDF readers) hold a full identified friction model
  (:class:`identification.friction.JointFriction`, :attr:`RobotModel.friction`).
* ``<transmission>`` with one ``<joint name=..>`` and one ``<actuator>``: the gear ratio from
  ``<actuator><mechanicalReduction>`` (ROS), else ``<transmission><mechanicalReduction>`` (old ROS form), else
  ``<actuator><drake:gear_ratio value=..>`` (:attr:`RobotModel.reduction`); the motor-side rotor inertia from
  ``<actuator><drake:rotor_inertia value=..>`` [kg m^2] (Drake's tag; URDF itself has none), reflected to the joint
  as Drake does: ``I_reflected = rotor_inertia * gear_ratio^2`` with ``gear_ratio`` from ``drake:gear_ratio``
  (default 1) (:attr:`RobotModel.rotor_inertia`). Transmissions coupling several joints are ignored.
* ``<collision>`` (else ``<visual>``) ``<geometry>``: ``box``, ``cylinder``, ``sphere``, ``capsule`` and ``mesh``
  (STL, binary or ASCII, and OBJ; ``package://`` names resolved against ``package_dirs`` and the URDF's parent
  folders; other mesh formats are skipped) give each moving body's bounding box in its joint frame
  (:attr:`RobotModel.body_boxes`), the default centre-of-mass box of the bounded LMI identification.

**Standard URDFs as published.** :func:`from_urdf` locks with Pinocchio's ``buildReducedModel``: every non-revolute
joint and every mimic joint (``lock_non_revolute``), the joints named in ``lock_joints``, every joint outside the
sub-chain chosen by ``base_link`` (the joints above it) and ``tip_link`` (the joints off the path from ``base_link``
to ``tip_link``); a locked joint sits at its ``lock_joints`` value, else at 0 clipped into its limits (fingers
closed for the Panda). Links beyond ``tip_link`` are dropped, with their mass; ``remove_bodies`` drops the inertia
(and geometry) of named links but keeps their frames. :meth:`RobotModel.add_payload` and
:meth:`RobotModel.subtract_payload` add or remove a rigid body from the prior. Link and joint names are kept
(:attr:`RobotModel.link_names`, :attr:`RobotModel.fixed_links`) and the export writes them back.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from identification.friction import JointFriction
from identification.parameters import inertia_to_params, model_params, params_to_inertia, set_model_params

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
    viscous: np.ndarray | None = None  # friction prior: viscous coefficient [Nm s/rad] (URDF damping), None: 0
    coulomb: np.ndarray | None = None  # friction prior: Coulomb coefficient [Nm] (URDF friction), None: 0
    reduction: np.ndarray | None = None  # gear ratio per joint (URDF transmission), None: unknown
    friction: JointFriction | None = field(default=None, repr=False)  # identified friction model, if any
    link_names: tuple[str, ...] | None = None  # root link, then the child link of each joint; None: link1..n
    fixed_links: tuple[tuple[str, str, str], ...] = ()  # (joint, parent link, child link) kept as fixed frames
    locked_joints: tuple[tuple[str, float], ...] = ()  # joints locked when loading, at position [rad or m]
    lock_reasons: tuple[tuple[str, str], ...] = ()  # (joint, why it was locked: "prismatic", "mimic", ...)
    notes: tuple[str, ...] = ()  # warnings of loading: unspecified limits, links without <inertial>, locked joints
    body_boxes: np.ndarray | None = field(default=None, repr=False)  # (n, 2, 3) geometry box per body [m], NaN: none

    @property
    def n(self) -> int:
        """Number of joints (= bodies)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints, joint 1 first."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def describe_joints(self) -> str:
        """``"7 joints (j1, ..., j7); locked: f1 (prismatic) at 0 m, ..."`` -- for messages about joint counts."""
        text = f"{self.n} joints ({', '.join(self.joint_names)})"
        if self.locked_joints:
            why = dict(self.lock_reasons)
            text += "; locked: " + ", ".join(f"{nm} ({why.get(nm, 'locked')}) at {pos:g}"
                                             for nm, pos in self.locked_joints)
        return text

    @property
    def friction_prior(self) -> np.ndarray:
        """Friction prior (n, 2): viscous [Nm s/rad] and Coulomb [Nm] per joint (zeros where unknown)."""
        out = np.zeros((self.n, 2))
        if self.viscous is not None:
            out[:, 0] = self.viscous
        if self.coulomb is not None:
            out[:, 1] = self.coulomb
        return out

    def body_index(self, body: int | str | None = None) -> int:
        """1-based body (= joint) index of ``body``: None (the last), an index ``1..n``, a joint or link name."""
        if body is None:
            return self.n
        if isinstance(body, (int, np.integer)):
            if not 1 <= int(body) <= self.n:
                raise ValueError(f"{self.name}: body index {body} is outside 1..{self.n}")
            return int(body)
        if body in self.joint_names:
            return self.joint_names.index(body) + 1
        if self.link_names is not None and body in self.link_names[1:]:
            return self.link_names.index(body)
        raise ValueError(f"{self.name}: no joint or moving link named {body!r}; joints {self.joint_names}"
                         + (f", links {list(self.link_names[1:])}" if self.link_names else ""))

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

    def add_payload(self, payload: Payload | float | pin.Inertia, body: int | str | None = None) -> RobotModel:
        """A copy with a rigid body added to ``body`` (default: the last) of the prior; stacks, unlike
        :meth:`with_payload`. ``payload``: a :class:`Payload`, a mass [kg] (the default box), or a ``pin.Inertia``
        in the body's joint frame."""
        return self._shift_inertia(payload, body, +1.0)

    def subtract_payload(self, payload: Payload | float | pin.Inertia, body: int | str | None = None) -> RobotModel:
        """A copy with a rigid body removed from ``body`` (default: the last), e.g. a tool the URDF includes but
        the arm does not carry. ``ValueError`` when what is left is not physical (mass <= 0 or a pseudo-inertia
        with a negative eigenvalue)."""
        return self._shift_inertia(payload, body, -1.0)

    def _shift_inertia(self, payload: Payload | float | pin.Inertia, body: int | str | None, sign: float
                       ) -> RobotModel:
        from identification.parameters import min_pseudo_inertia_eigs

        if isinstance(payload, (int, float)):
            payload = Payload(mass=float(payload))
        inertia = payload.inertia() if isinstance(payload, Payload) else payload
        j = self.body_index(body)
        p = inertia_to_params(self.model.inertias[j]) + sign * inertia_to_params(inertia)
        if not p[0] > 0 or min_pseudo_inertia_eigs(p, 1)[0] < -1e-12:
            raise ValueError(f"{self.name}: removing {inertia.mass:g} kg from body {j} "
                             f"({self.model.inertias[j].mass:g} kg) leaves a non-physical body")
        model = self.model.copy()
        model.inertias[j] = params_to_inertia(p)
        return replace(self, model=model)

    def with_friction(self, friction: JointFriction | None, as_prior: bool = True) -> RobotModel:
        """A copy carrying the identified ``friction``; with ``as_prior`` its viscous and Coulomb coefficients
        also become the friction prior (:attr:`viscous`, :attr:`coulomb`)."""
        if friction is None:
            return replace(self, friction=None)
        if friction.n != self.n:
            raise ValueError(f"{self.name}: friction for {friction.n} joints given to a {self.n}-joint robot")
        if not as_prior:
            return replace(self, friction=friction)
        fv, fc = friction.viscous_coulomb()
        return replace(self, friction=friction, viscous=fv, coulomb=fc)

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
        """URDF text of this model; written if ``path``.

        Current inertias (payload merged into the last link), the original link and joint names, fixed and locked
        links as fixed joints, the friction prior (or the identified :attr:`friction`) in ``<dynamics>``, gear ratio
        and rotor inertia in ``<transmission>`` (module docstring).
        """
        text = model_to_urdf(self.model, self.name, self.q_min, self.q_max, self.qd_max, self.tau_max,
                             link_names=self.link_names, fixed_links=self.fixed_links, viscous=self.viscous,
                             coulomb=self.coulomb, rotor_inertia=self.rotor_inertia, reduction=self.reduction,
                             friction=self.friction, locked_joints=dict(self.locked_joints))
        if path is not None:
            Path(path).write_text(text)
        return text


def _subtract_inertia(total: pin.Inertia, part: pin.Inertia) -> pin.Inertia:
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
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
DRAKE_NS = "http://drake.mit.edu"  # namespace of Drake's URDF extensions (drake:rotor_inertia, drake:gear_ratio)
_UNBOUNDED = 1e300  # position limit given to Pinocchio for a continuous joint read as revolute


def _check_serial_revolute(model: pin.Model, source: str) -> None:
    for j in range(1, model.njoints):
        if model.parents[j] != j - 1:
            raise ValueError(f"{source}: joint {model.names[j]!r} is not a serial chain (parent {model.parents[j]}); "
                             "choose the arm with tip_link=... or lock the other joints with lock_joints=...")
        short = model.joints[j].shortname()
        if short not in _REVOLUTE:
            raise ValueError(f"{source}: joint {model.names[j]!r} is {short}; only revolute joints are supported "
                             "(lock it with lock_joints=... or lock_non_revolute=True)")


def _local(tag: str) -> str:
    """Tag name without namespace or prefix: ``{ns}rotor_inertia`` / ``drake:rotor_inertia`` -> ``rotor_inertia``."""
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def _children(elem: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in elem if _local(c.tag) == name]


def _child(elem: ET.Element, name: str) -> ET.Element | None:
    found = _children(elem, name)
    return found[0] if found else None


def _floats(text: str | None, default: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    return np.asarray(default, dtype=float) if text is None else np.array([float(x) for x in text.split()])


def _origin(elem: ET.Element | None) -> pin.SE3:
    """``<origin xyz rpy>`` child of ``elem`` as an SE3 (identity where absent)."""
    o = None if elem is None else _child(elem, "origin")
    if o is None:
        return pin.SE3.Identity()
    rpy = _floats(o.get("rpy"))
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), _floats(o.get("xyz")))


def _parse_urdf(path: Path) -> ET.ElementTree:
    text = path.read_text()
    try:
        return ET.ElementTree(ET.fromstring(text))
    except ET.ParseError as exc:
        if "unbound prefix" in str(exc) and "xmlns:drake" not in text:  # Drake tags without the declaration
            try:
                return ET.ElementTree(ET.fromstring(re.sub(r"<robot\b", f'<robot xmlns:drake="{DRAKE_NS}"', text,
                                                           count=1)))
            except ET.ParseError:
                pass
        raise ValueError(f"{path}: malformed URDF (XML error: {exc})") from exc


@dataclass
class _UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    elem: ET.Element
    mimic: bool
    lower: float
    upper: float


def _urdf_joints(root: ET.Element) -> dict[str, _UrdfJoint]:
    out = {}
    for j in _children(root, "joint"):
        parent, child, lim = _child(j, "parent"), _child(j, "child"), _child(j, "limit")
        if parent is None or child is None:
            continue  # Pinocchio reports it
        lower = float(lim.get("lower", 0.0)) if lim is not None else 0.0
        upper = float(lim.get("upper", 0.0)) if lim is not None else 0.0
        out[j.get("name", "")] = _UrdfJoint(j.get("name", ""), j.get("type", ""), parent.get("link", ""),
                                            child.get("link", ""), j, _child(j, "mimic") is not None, lower, upper)
    return out


def _subtree(link: str, children_of: dict[str, list[_UrdfJoint]]) -> list[_UrdfJoint]:
    out, stack = [], [link]
    while stack:
        for jt in children_of.get(stack.pop(), []):
            out.append(jt)
            stack.append(jt.child)
    return out


# --- geometry: bounding boxes of collision / visual shapes ---------------------------------------------------------
def _resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]) -> Path | None:
    if filename.startswith("file://"):
        p = Path(filename[len("file://"):])
        return p if p.is_file() else None
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        roots = [Path(d) for d in package_dirs] + [urdf_dir, *urdf_dir.parents]
        for d in roots:
            for cand in (d / pkg / rest, d / rest if d.name == pkg else None):
                if cand is not None and cand.is_file():
                    return cand
        return None
    p = Path(filename)
    p = p if p.is_absolute() else urdf_dir / p
    return p if p.is_file() else None


def _mesh_vertices(path: Path) -> np.ndarray | None:
    """Vertices (k, 3) of an STL (binary or ASCII) or OBJ mesh, in the mesh's own units; None for other formats."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".stl":
            raw = path.read_bytes()
            if len(raw) >= 84:
                count = int(np.frombuffer(raw[80:84], dtype="<u4")[0])
                if len(raw) == 84 + 50 * count:
                    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
                    return np.frombuffer(raw, dtype=rec, count=count, offset=84)["v"].reshape(-1, 3).astype(float)
            text = raw.decode("ascii", errors="ignore")
            v = re.findall(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)", text)
            return np.array(v, dtype=float) if v else None
        if suffix == ".obj":
            v = re.findall(r"^v\s+(\S+)\s+(\S+)\s+(\S+)", path.read_text(errors="ignore"), flags=re.M)
            return np.array(v, dtype=float) if v else None
    except (OSError, ValueError):
        return None
    return None


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _shape_points(geom: ET.Element, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]) -> np.ndarray | None:
    """Corners (8, 3) of the bounding box of one ``<geometry>`` in its own frame [m], None if unknown."""
    for shape in geom:
        kind = _local(shape.tag)
        if kind == "box":
            h = 0.5 * _floats(shape.get("size"))
            return _box_corners(-h, h)
        if kind in ("cylinder", "capsule"):
            r, length = float(shape.get("radius", 0.0)), float(shape.get("length", 0.0))
            hz = 0.5 * length + (r if kind == "capsule" else 0.0)
            return _box_corners(np.array([-r, -r, -hz]), np.array([r, r, hz]))
        if kind == "sphere":
            r = float(shape.get("radius", 0.0))
            return _box_corners(-np.full(3, r), np.full(3, r))
        if kind == "mesh":
            path = _resolve_mesh(shape.get("filename", ""), urdf_dir, package_dirs)
            v = None if path is None else _mesh_vertices(path)
            if v is None or v.size == 0:
                return None
            v = v * _floats(shape.get("scale"), (1.0, 1.0, 1.0))
            return _box_corners(v.min(axis=0), v.max(axis=0))
    return None


def _link_points(link: ET.Element, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]) -> np.ndarray | None:
    """Bounding-box corners of a link's collision shapes (else its visual ones), in the link frame [m]."""
    for kind in ("collision", "visual"):
        pts = []
        for el in _children(link, kind):
            geom = _child(el, "geometry")
            corners = None if geom is None else _shape_points(geom, urdf_dir, package_dirs)
            if corners is not None:
                o = _origin(el)
                pts.append(corners @ np.asarray(o.rotation).T + np.asarray(o.translation))
        if pts:
            return np.vstack(pts)
    return None


# --- transmissions and friction attributes --------------------------------------------------------------------------
def _transmissions(root: ET.Element) -> dict[str, tuple[float | None, float | None]]:
    """joint name -> (gear ratio, reflected rotor inertia [kg m^2]) of single-joint transmissions (module docstring)."""
    out: dict[str, tuple[float | None, float | None]] = {}
    for tr in _children(root, "transmission"):
        joints, acts = _children(tr, "joint"), _children(tr, "actuator")
        if len(joints) != 1 or len(acts) > 1:
            continue
        act = acts[0] if acts else None
        red = None
        for holder in (act, tr, joints[0]):
            if holder is None:
                continue
            for tag in ("mechanicalReduction", "mechanical_reduction"):
                el = _child(holder, tag)
                if red is None and el is not None and el.text and el.text.strip():
                    red = float(el.text)
        gear_el = None if act is None else _child(act, "gear_ratio")
        gear = float(gear_el.get("value", 1.0)) if gear_el is not None else None
        rot_el = None if act is None else _child(act, "rotor_inertia")
        rotor = None
        if rot_el is not None:
            rotor = float(rot_el.get("value", 0.0)) * (gear if gear is not None else 1.0) ** 2
        if red is None:
            red = gear
        out[joints[0].get("name", "")] = (red, rotor)
    return out


def _friction_attrs(joints: Sequence[_UrdfJoint]) -> JointFriction | None:
    """The identified friction model written by :func:`model_to_urdf` on ``<dynamics>``, if every joint has one."""
    dyn = [_child(jt.elem, "dynamics") for jt in joints]
    if not joints or any(d is None or d.get("friction_model") is None for d in dyn):
        return None
    models = {d.get("friction_model") for d in dyn}
    if len(models) != 1:
        return None
    model = models.pop()
    coeffs = np.stack([_floats(d.get("friction_coefficients"), ()) for d in dyn])
    vr = None if any(d.get("friction_velocity_range") is None for d in dyn) else np.stack(
        [_floats(d.get("friction_velocity_range")) for d in dyn])
    st = None if any(d.get("friction_stribeck") is None for d in dyn) else np.stack(
        [_floats(d.get("friction_stribeck")) for d in dyn])
    eps = float(dyn[0].get("friction_coulomb_eps", JointFriction.coulomb_eps))
    return JointFriction(model, coeffs, vr, st, eps)


def _inertial_of(link: ET.Element) -> tuple[float, np.ndarray] | None:
    """``(mass [kg], inertia (3, 3) [kg m^2])`` of a link's ``<inertial>``, None where it has none."""
    el = _child(link, "inertial")
    if el is None:
        return None
    m_el, i_el = _child(el, "mass"), _child(el, "inertia")
    mass = float(m_el.get("value", 0.0)) if m_el is not None else 0.0
    g = (lambda k: float(i_el.get(k, 0.0))) if i_el is not None else (lambda k: 0.0)
    inertia = np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]])
    return mass, inertia


def _check_inertials(path: Path, links: Mapping[str, ET.Element]) -> None:
    """``ValueError`` naming the first link whose ``<inertial>`` cannot be a rigid body (``links``: those whose
    inertia reaches the prior, i.e. moved by a joint of the arm; links fixed to the ground do not matter).

    Refused: a mass that is negative or not finite, inertia on a massless link, an inertia matrix (about the COM)
    with a negative principal moment or whose principal moments violate the triangle inequality
    ``I1 + I2 >= I3`` (each a sum of two non-negative second moments of the mass). A zero moment is accepted (a
    point mass or a thin rod, the physical limits), as is mass 0 with zero inertia (a frame).
    """
    for name, link in links.items():
        try:
            got = _inertial_of(link)
        except ValueError as exc:
            raise ValueError(f"{path}: link {name!r}: <inertial> holds a value that is not a number ({exc})") from exc
        if got is None:
            continue
        mass, inertia = got
        where = f"{path}: link {name!r}: <inertial>"
        if not (math.isfinite(mass) and mass >= 0):
            raise ValueError(f"{where} mass {mass:g} kg: a mass must be a finite number >= 0 kg (not physical)")
        if not np.all(np.isfinite(inertia)):
            raise ValueError(f"{where} inertia {inertia[np.triu_indices(3)].tolist()}: not finite")
        scale = float(np.abs(inertia).max())
        if mass == 0:
            if scale > 0:
                raise ValueError(f"{where} has mass 0 kg but a non-zero inertia (ixx..izz "
                                 f"{inertia[np.triu_indices(3)].tolist()} kg m^2): not physical")
            continue
        moments = np.linalg.eigvalsh(inertia)
        tol = 1e-9 * max(scale, 1e-12)
        if moments[0] < -tol:
            raise ValueError(f"{where} inertia is not positive (semi-)definite: principal moments "
                             f"{' '.join(f'{x:.4g}' for x in moments)} kg m^2 (ixx..izz "
                             f"{inertia[np.triu_indices(3)].tolist()}); not physical")
        if moments[0] + moments[1] < moments[2] - tol:
            raise ValueError(f"{where} principal moments {' '.join(f'{x:.4g}' for x in moments)} kg m^2 violate the "
                             f"triangle inequality I1 + I2 >= I3 ({moments[0] + moments[1]:.4g} < {moments[2]:.4g}); "
                             "not physical")


def _massless_bodies(path: Path, model: pin.Model, names: Sequence[str], arm: Sequence[_UrdfJoint],
                     links: Mapping[str, ET.Element], remove_bodies: Sequence[str]) -> list[str]:
    """Notes (warnings) for the arm's links without ``<inertial>``; ``ValueError`` where such a link leaves a
    moving body massless although it carries further joints of the arm (a silently massless link would make the
    prior wrong). Links joined by fixed joints (frames such as ``tool0``) are not named: a frame without mass is
    ordinary. ``remove_bodies`` makes a link massless on purpose.
    """
    notes = []
    n = len(names)
    for k, jt in enumerate(arm):
        if jt.child in remove_bodies or jt.child not in links or _child(links[jt.child], "inertial") is not None:
            continue
        body_mass = float(model.inertias[k + 1].mass)
        if body_mass <= 0 and k + 1 < n:
            raise ValueError(f"{path}: link {jt.child!r} (moved by joint {jt.name!r}) has no <inertial> and nothing "
                             f"fixed to it has mass, yet it carries joints {', '.join(names[k + 1:])}: the prior would "
                             "be massless there; give it an <inertial> (or name it in remove_bodies to accept that)")
        notes.append(f"link {jt.child!r} (moved by joint {jt.name!r}) has no <inertial>: massless in the prior"
                     + (f" (its body keeps {body_mass:.4g} kg of the links fixed to it)" if body_mass > 0 else ""))
    return notes


def from_urdf(path: str | os.PathLike, drive_gain: Sequence[float] | None = None, name: str | None = None,
              qdd_max: Sequence[float] | float = DEFAULT_QDD_MAX,
              rotor_inertia: Sequence[float] | None = None, *, base_link: str | None = None,
              tip_link: str | None = None, lock_joints: Mapping[str, float] | Sequence[str] | None = None,
              lock_non_revolute: bool = True, remove_bodies: Sequence[str] = (),
              package_dirs: Sequence[str | os.PathLike] = ()) -> RobotModel:
    """A serial revolute arm from a URDF, as published (the module docstring lists the tags read).

    ``drive_gain`` [Nm/A] converts motor current to joint torque (defaults to 1: the data holds torque);
    ``qdd_max`` [rad/s^2] (URDF holds no acceleration limit); ``rotor_inertia`` [kg m^2] reflected, overriding the
    URDF's transmissions. ``base_link`` / ``tip_link``: the arm's sub-chain (default: the URDF's root link / the whole
    tree); ``lock_joints``: joints to lock, with positions [rad or m] (a sequence of names locks at 0 clipped into the
    limits); ``lock_non_revolute``: lock every non-revolute and every mimic joint (else they are an error);
    ``remove_bodies``: links whose inertia and geometry leave the prior (frames kept); ``package_dirs``: folders
    searched for ``package://`` meshes. Limits come from the URDF's ``<limit>`` tags.

    Raises ``FileNotFoundError`` or ``ValueError`` naming the file when it is missing or malformed, and
    ``ValueError`` naming an unknown link or joint, or a joint that leaves the chain non-serial.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    tree = _parse_urdf(path)
    root = tree.getroot()
    links = {ln.get("name", ""): ln for ln in _children(root, "link")}
    joints = _urdf_joints(root)
    children_of: dict[str, list[_UrdfJoint]] = {}
    for jt in joints.values():
        children_of.setdefault(jt.parent, []).append(jt)
    roots = [ln for ln in links if ln not in {jt.child for jt in joints.values()}]
    if not roots:
        raise ValueError(f"{path}: malformed URDF (no root link: every link is some joint's child)")
    for what, ln in (("base_link", base_link), ("tip_link", tip_link), *(("remove_bodies", b) for b in remove_bodies)):
        if ln is not None and ln not in links:
            raise ValueError(f"{path}: {what} {ln!r} is not a link of this URDF; links: {sorted(links)}")
    base = base_link or (roots[0] if len(roots) == 1 else None)
    # joints on the path base -> tip (all of the subtree of base without a tip)
    if base is not None:
        in_base = {jt.name for jt in _subtree(base, children_of)}
    else:
        in_base = set(joints)
    dropped: set[str] = set()  # joints (and their child links) beyond the tip
    on_path: set[str] | None = None
    if tip_link is not None:
        dropped = {jt.name for jt in _subtree(tip_link, children_of)}
        on_path, link = set(), tip_link
        parent_joint = {jt.child: jt for jt in joints.values()}
        while link in parent_joint and link != base:
            on_path.add(parent_joint[link].name)
            link = parent_joint[link].parent
        if link != base:
            raise ValueError(f"{path}: tip_link {tip_link!r} is not below base_link {base!r}")
    locks: dict[str, float | None] = {}
    reasons: dict[str, str] = {}  # why each joint is locked (named in the notes and in joint-count errors)
    if lock_joints is not None:
        items = lock_joints.items() if isinstance(lock_joints, Mapping) else ((k, None) for k in lock_joints)
        for k, v in items:
            if k not in joints:
                raise ValueError(f"{path}: lock_joints names {k!r}, not a joint of this URDF; joints: {sorted(joints)}")
            locks[k] = None if v is None else float(v)
            reasons[k] = "lock_joints"
    for jt in joints.values():
        if jt.name in dropped or jt.type == "fixed":
            continue
        off_chain = jt.name not in in_base or (on_path is not None and jt.name not in on_path)
        special = jt.type not in ("revolute", "continuous") or jt.mimic
        if off_chain or (special and lock_non_revolute):
            locks.setdefault(jt.name, None)
            kind = ", ".join(([jt.type] if jt.type not in ("revolute", "continuous") else [])
                             + (["mimic"] if jt.mimic else []))
            why = "outside the base_link..tip_link chain" if off_chain else kind
            reasons[jt.name] = why + (", in lock_joints" if jt.name in reasons else "")
    # the XML Pinocchio reads: beyond-tip links dropped, removed inertias dropped, continuous -> unbounded revolute
    dropped_links = {joints[j].child for j in dropped}
    continuous = set()
    for elem in list(root):
        tag, nm = _local(elem.tag), elem.get("name", "")
        if (tag == "joint" and nm in dropped) or (tag == "link" and nm in dropped_links):
            root.remove(elem)
        elif tag == "link" and nm in remove_bodies:
            for el in _children(elem, "inertial"):
                elem.remove(el)
        elif tag == "joint" and elem.get("type") == "continuous":
            continuous.add(nm)
            elem.set("type", "revolute")
            lim = _child(elem, "limit")
            if lim is None:
                lim = ET.SubElement(elem, "limit", effort="0", velocity="0")
            lim.set("lower", f"{-_UNBOUNDED:g}")
            lim.set("upper", f"{_UNBOUNDED:g}")
    try:
        full = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise ValueError(f"{path}: Pinocchio could not build a model from this URDF: {exc}") from exc
    q_ref = pin.neutral(full)
    lock_ids, locked = [], []
    for jname, val in locks.items():
        if jname in dropped or not full.existJointName(jname):
            continue
        jid = full.getJointId(jname)
        jt = joints[jname]
        if full.joints[jid].nq == 1:
            if val is None:
                lo, hi = (jt.lower, jt.upper) if jt.lower < jt.upper else (-np.inf, np.inf)
                val = float(np.clip(0.0, lo, hi))
            q_ref[full.joints[jid].idx_q] = val
            locked.append((jname, float(val)))
        else:
            locked.append((jname, float("nan")))
        lock_ids.append(jid)
    model = pin.buildReducedModel(full, sorted(lock_ids), q_ref) if lock_ids else full
    locked_text = ", ".join(f"{nm} ({reasons.get(nm, 'locked')})" for nm, _ in locked)
    moved = {k for k in links if k not in dropped_links and k not in remove_bodies and model.existFrame(k, pin.BODY)
             and model.frames[model.getFrameId(k, pin.BODY)].parentJoint}
    _check_inertials(path, {k: links[k] for k in moved})
    if model.nv == 0:
        raise ValueError(f"{path}: URDF has no movable joint" + (f" left after locking {locked_text}" if lock_ids
                                                                 else ""))
    _check_serial_revolute(model, str(path))
    n = model.nv
    notes = [f"locked joint {nm!r} ({reasons.get(nm, 'locked')}) at {pos:g}" for nm, pos in locked]
    gain = np.ones(n) if drive_gain is None else np.asarray(drive_gain, dtype=float)
    if gain.shape != (n,):
        raise ValueError(f"drive_gain must have {n} entries for {path}, got {gain.shape} (joints "
                         f"{', '.join(model.names[j] for j in range(1, model.njoints))}"
                         + (f"; locked: {locked_text})" if locked else ")"))
    qdd = np.broadcast_to(np.asarray(qdd_max, dtype=float), (n,)).copy()
    names = [model.names[j] for j in range(1, model.njoints)]
    arm = [joints[nm] for nm in names]
    notes += _massless_bodies(path, model, names, arm, links, remove_bodies)
    trans = _transmissions(root)
    red = np.array([trans.get(nm, (None, None))[0] or np.nan for nm in names])
    if rotor_inertia is not None:
        rotor = np.asarray(rotor_inertia, dtype=float)
    else:
        rotor = np.array([trans.get(nm, (None, None))[1] or 0.0 for nm in names])
    damping, coul = np.zeros(n), np.zeros(n)
    for k, jt in enumerate(arm):
        d = _child(jt.elem, "dynamics")
        if d is not None:
            damping[k] = float(d.get("damping", 0.0))
            coul[k] = float(d.get("friction", 0.0))
    q_min = np.asarray(model.lowerPositionLimit, dtype=float).copy()
    q_max = np.asarray(model.upperPositionLimit, dtype=float).copy()
    for k, nm in enumerate(names):
        if nm in continuous:
            q_min[k], q_max[k] = -np.inf, np.inf
    qd_max = np.asarray(model.velocityLimit, dtype=float).copy()
    tau_max = np.asarray(model.effortLimit, dtype=float).copy()
    for k, jt in enumerate(arm):  # 0 (common in CAD exports) or absent: unspecified, no limit, and a note
        unset = []
        lim = _child(jt.elem, "limit")
        for arr, attr in ((qd_max, "velocity"), (tau_max, "effort")):
            if not (np.isfinite(arr[k]) and arr[k] > 0):
                arr[k] = np.inf
                unset.append(f"{attr}={'absent' if lim is None or lim.get(attr) is None else lim.get(attr)!r}")
        if jt.name not in continuous and q_min[k] == q_max[k]:
            q_min[k], q_max[k] = -np.inf, np.inf
            unset.append(f"lower=upper={jt.lower:g}")
        if unset:
            notes.append(f"joint {jt.name!r}: URDF <limit> {' '.join(unset)} read as unspecified (no limit checked)")
    top = base if base is not None else roots[0]
    link_names = (roots[0] if len(roots) == 1 else top, *(jt.child for jt in arm))
    fixed = tuple((jt.name, jt.parent, jt.child) for jt in joints.values()
                  if jt.name not in dropped and jt.name not in names)
    # geometry boxes of the moving bodies, in their joint frames
    boxes = np.full((n, 2, 3), np.nan)
    for lname, lel in links.items():
        if lname in dropped_links or lname in remove_bodies or not model.existFrame(lname, pin.BODY):
            continue
        f = model.frames[model.getFrameId(lname, pin.BODY)]
        if f.parentJoint == 0:
            continue
        pts = _link_points(lel, path.parent, package_dirs)
        if pts is None:
            continue
        pts = pts @ np.asarray(f.placement.rotation).T + np.asarray(f.placement.translation)
        b = boxes[f.parentJoint - 1]
        b[0] = np.fmin(b[0], pts.min(axis=0))
        b[1] = np.fmax(b[1], pts.max(axis=0))
    return RobotModel(
        name=name or (model.name or path.stem),
        model=model,
        q_min=q_min,
        q_max=q_max,
        qd_max=qd_max,
        qdd_max=qdd,
        tau_max=tau_max,
        drive_gain=gain,
        rotor_inertia=rotor,
        viscous=damping,
        coulomb=coul,
        reduction=None if np.all(np.isnan(red)) else red,
        friction=_friction_attrs(arm),
        link_names=link_names,
        fixed_links=fixed,
        locked_joints=tuple(locked),
        lock_reasons=tuple((nm, reasons.get(nm, "locked")) for nm, _ in locked),
        notes=tuple(notes),
        body_boxes=None if np.all(np.isnan(boxes)) else boxes,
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


def _frame_placement(model: pin.Model, link: str, primary: dict[str, int]) -> tuple[int, pin.SE3] | None:
    """(parent joint, placement in that joint's frame) of link ``link``; None if the model has no such frame."""
    if link in primary:
        return primary[link], pin.SE3.Identity()
    if model.existFrame(link, pin.BODY):
        f = model.frames[model.getFrameId(link, pin.BODY)]
        return int(f.parentJoint), f.placement
    return None


def model_to_urdf(model: pin.Model, name: str, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray,
                  tau_max: np.ndarray, *, link_names: Sequence[str] | None = None,
                  fixed_links: Sequence[tuple[str, str, str]] = (), viscous: np.ndarray | None = None,
                  coulomb: np.ndarray | None = None, rotor_inertia: np.ndarray | None = None,
                  reduction: np.ndarray | None = None, friction: JointFriction | None = None,
                  locked_joints: Mapping[str, float] | None = None) -> str:
    """URDF text for a serial revolute Pinocchio model; inertias written about each body's COM.

    ``link_names``: root link then each joint's child link (default ``base_link, link1..n``); ``fixed_links``:
    ``(joint, parent link, child link)`` written as massless fixed joints at their frame placements (their mass is
    in the moving body that carries them); ``viscous`` [Nm s/rad] / ``coulomb`` [Nm] (or the identified
    ``friction``, which also writes its full model as extra ``<dynamics>`` attributes): ``<dynamics damping
    friction>``; ``reduction`` and ``rotor_inertia`` (reflected [kg m^2]): one ``<transmission>`` per joint with
    ``mechanicalReduction``, ``drake:gear_ratio`` and the motor-side ``drake:rotor_inertia = I / ratio^2``;
    ``locked_joints``: a comment noting where each locked joint was fixed.
    """
    _check_serial_revolute(model, name)
    n = model.njoints - 1
    names = list(link_names) if link_names is not None else ["base_link", *(f"link{j}" for j in range(1, n + 1))]
    if len(names) != n + 1:
        raise ValueError(f"{name}: {len(names)} link names given for a root and {n} bodies")
    ET.register_namespace("drake", DRAKE_NS)
    robot = ET.Element("robot", name=name)
    ET.SubElement(robot, "link", name=names[0])
    fv, fc = (friction.viscous_coulomb() if friction is not None
              else (np.zeros(n) if viscous is None else np.asarray(viscous, dtype=float),
                    np.zeros(n) if coulomb is None else np.asarray(coulomb, dtype=float)))
    for j in range(1, n + 1):
        link = ET.SubElement(robot, "link", name=names[j])
        inertia = model.inertias[j]
        inert = ET.SubElement(link, "inertial")
        ET.SubElement(inert, "origin", xyz=_fmt(inertia.lever), rpy="0 0 0")
        ET.SubElement(inert, "mass", value=f"{inertia.mass:.17g}")
        ic = np.asarray(inertia.inertia)
        ET.SubElement(inert, "inertia", ixx=f"{ic[0, 0]:.17g}", ixy=f"{ic[0, 1]:.17g}", ixz=f"{ic[0, 2]:.17g}",
                      iyy=f"{ic[1, 1]:.17g}", iyz=f"{ic[1, 2]:.17g}", izz=f"{ic[2, 2]:.17g}")
        unbounded = not (np.isfinite(q_min[j - 1]) and np.isfinite(q_max[j - 1]))
        joint = ET.SubElement(robot, "joint", name=model.names[j], type="continuous" if unbounded else "revolute")
        ET.SubElement(joint, "parent", link=names[j - 1])
        ET.SubElement(joint, "child", link=names[j])
        pl = model.jointPlacements[j]
        ET.SubElement(joint, "origin", xyz=_fmt(pl.translation), rpy=_fmt(pin.rpy.matrixToRpy(pl.rotation)))
        ET.SubElement(joint, "axis", xyz=_fmt(joint_axis(model, j)))
        lim = {k: f"{v:.17g}" if np.isfinite(v) else "0"  # 0: unspecified, as read by from_urdf
               for k, v in (("velocity", qd_max[j - 1]), ("effort", tau_max[j - 1]))}
        if not unbounded:
            lim = dict(lower=f"{q_min[j - 1]:.17g}", upper=f"{q_max[j - 1]:.17g}", **lim)
        ET.SubElement(joint, "limit", **lim)
        dyn = {}
        if fv[j - 1] != 0 or fc[j - 1] != 0 or friction is not None:
            dyn = dict(damping=f"{fv[j - 1]:.17g}", friction=f"{fc[j - 1]:.17g}")
        if friction is not None:
            dyn["friction_model"] = friction.model
            dyn["friction_coefficients"] = _fmt(friction.coefficients[j - 1])
            if friction.velocity_range is not None:
                dyn["friction_velocity_range"] = _fmt(friction.velocity_range[j - 1])
            if friction.stribeck is not None:
                dyn["friction_stribeck"] = _fmt(friction.stribeck[j - 1])
            dyn["friction_coulomb_eps"] = f"{friction.coulomb_eps:.17g}"
        if dyn:
            ET.SubElement(joint, "dynamics", **dyn)
    primary = {nm: j for j, nm in enumerate(names)}
    for jname, parent, child in fixed_links:
        pc, pp = _frame_placement(model, child, primary), _frame_placement(model, parent, primary)
        if pc is None:
            continue
        if pp is None or pp[0] != pc[0]:  # parent not in the model: hang the link on the body that carries it
            parent, pp = names[pc[0]], (pc[0], pin.SE3.Identity())
        rel = pp[1].inverse() * pc[1]
        if locked_joints and jname in locked_joints:
            robot.append(ET.Comment(f" {jname}: locked at q = {locked_joints[jname]:.17g} when loaded "))
        ET.SubElement(robot, "link", name=child)
        joint = ET.SubElement(robot, "joint", name=jname, type="fixed")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        ET.SubElement(joint, "origin", xyz=_fmt(rel.translation), rpy=_fmt(pin.rpy.matrixToRpy(rel.rotation)))
    for j in range(1, n + 1):
        ratio = None if reduction is None or not np.isfinite(reduction[j - 1]) else float(reduction[j - 1])
        ia = 0.0 if rotor_inertia is None else float(rotor_inertia[j - 1])
        if ratio is None and ia == 0.0:
            continue
        tr = ET.SubElement(robot, "transmission", name=f"{model.names[j]}_transmission")
        ET.SubElement(tr, "type").text = "transmission_interface/SimpleTransmission"
        tj = ET.SubElement(tr, "joint", name=model.names[j])
        ET.SubElement(tj, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        act = ET.SubElement(tr, "actuator", name=f"{model.names[j]}_motor")
        r = 1.0 if ratio is None else ratio
        ET.SubElement(act, "mechanicalReduction").text = f"{r:.17g}"
        ET.SubElement(act, f"{{{DRAKE_NS}}}gear_ratio", value=f"{r:.17g}")
        ET.SubElement(act, f"{{{DRAKE_NS}}}rotor_inertia", value=f"{ia / r**2:.17g}")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
