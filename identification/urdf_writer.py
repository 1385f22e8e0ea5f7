"""URDF export of a serial revolute arm (:func:`model_to_urdf`, behind :meth:`identification.robot.RobotModel.to_urdf`).

The tags written are those :func:`identification.urdf.from_urdf` reads (its module docstring lists them), so a
model survives the round trip. This module does not import :mod:`identification.robot` (``RobotModel.to_urdf``
calls it); the reader, which builds a ``RobotModel``, lives in :mod:`identification.urdf`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from identification.friction import JointFriction
from identification.kinematics import check_serial_revolute, joint_axis

DRAKE_NS = "http://drake.mit.edu"  # namespace of Drake's URDF extensions (drake:rotor_inertia, drake:gear_ratio)


def _fmt(v: Sequence[float]) -> str:
    return " ".join(f"{x:.17g}" for x in v)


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
    check_serial_revolute(model, name)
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
        _write_moving_link(robot, model, j, names, (q_min, q_max, qd_max, tau_max), fv, fc, friction)
    _write_fixed_links(robot, model, names, fixed_links, locked_joints)
    _write_transmissions(robot, model, reduction, rotor_inertia)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _write_moving_link(robot, model: pin.Model, j: int, names: list[str], limits: tuple, fv: np.ndarray,
                       fc: np.ndarray, friction: JointFriction | None) -> None:
    """Body ``j``'s ``<link>`` (inertia about its COM) and its ``<joint>`` (placement, axis, limits, dynamics);
    ``limits``: ``(q_min, q_max, qd_max, tau_max)``."""
    q_min, q_max, qd_max, tau_max = limits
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


def _write_fixed_links(robot, model: pin.Model, names: list[str], fixed_links: Sequence[tuple[str, str, str]],
                       locked_joints: Mapping[str, float] | None) -> None:
    """The ``fixed_links`` as massless fixed joints at their frame placements (a locked joint with a comment)."""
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


def _write_transmissions(robot, model: pin.Model, reduction: np.ndarray | None,
                         rotor_inertia: np.ndarray | None) -> None:
    """One ``<transmission>`` per joint with a reduction or a rotor inertia: ``mechanicalReduction``,
    ``drake:gear_ratio`` and the motor-side ``drake:rotor_inertia = I / ratio^2``."""
    for j in range(1, model.njoints):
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
