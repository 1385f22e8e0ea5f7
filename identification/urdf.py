"""Any serial revolute arm from a URDF, as published (:func:`from_urdf`); the export is
:func:`identification.urdf_writer.model_to_urdf` (re-exported here), behind :meth:`RobotModel.to_urdf`.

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
  (``package://`` names resolved against ``package_dirs`` and the URDF's parent folders) give each moving body's
  bounding box in its joint frame (:attr:`RobotModel.body_boxes`), the default centre-of-mass box of the bounded
  LMI identification. Each shape is built as Pinocchio builds its geometry, with coal (``coal.Box``, ...;
  meshes by ``coal.MeshLoader``, i.e. assimp: STL, OBJ, DAE and the other formats it reads), and its local
  bounding box (``computeLocalAABB``) is carried into the joint frame by the shape's and the link's placements.
  A mesh that is missing or unreadable is skipped, so a URDF published without its meshes (the UR10e's) still
  loads. Not ``pinocchio.buildGeomFromUrdf``: it refuses the whole URDF when one mesh is missing ("Mesh ... could
  not be found"), and it resolves mesh names without the URDF's folder. Assimp holds vertices in single
  precision: boxes of meshes given in double-precision text (OBJ, ASCII STL) are rounded to float32 (~1e-8 m).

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
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from identification.friction import JointFriction
from identification.kinematics import check_serial_revolute
from identification.robot import RobotModel
from identification.urdf_writer import DRAKE_NS, model_to_urdf

__all__ = ["DEFAULT_QDD_MAX", "from_urdf", "model_to_urdf"]

DEFAULT_QDD_MAX = 10.0  # rad/s^2, used for URDF arms (URDF holds no acceleration limit)
_SHAPES = ("box", "cylinder", "capsule", "sphere", "mesh")  # URDF shape elements that give a link box
_UNBOUNDED = 1e300  # position limit given to Pinocchio for a continuous joint read as revolute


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


# --- geometry: bounding boxes of collision / visual shapes (coal; module docstring) --------------------------------
def _resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]) -> Path | None:
    """The mesh file a URDF ``filename`` (``package://``, ``file://``, absolute or relative) names; None if absent."""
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


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _coal_shape(shape: ET.Element, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]
                ) -> coal.CollisionGeometry | None:
    """The coal geometry of one URDF shape element (sizes [m]), as Pinocchio builds it; None if unknown or if its
    mesh is missing or cannot be read (module docstring)."""
    kind = _local(shape.tag)
    if kind == "box":
        size = _floats(shape.get("size"))
        if size.shape != (3,):
            raise ValueError(f"<box size={shape.get('size')!r}>: a box size is 3 numbers [m]")
        return coal.Box(*size)
    if kind == "cylinder":
        return coal.Cylinder(float(shape.get("radius", 0.0)), float(shape.get("length", 0.0)))
    if kind == "capsule":
        return coal.Capsule(float(shape.get("radius", 0.0)), float(shape.get("length", 0.0)))
    if kind == "sphere":
        return coal.Sphere(float(shape.get("radius", 0.0)))
    if kind == "mesh":
        path = _resolve_mesh(shape.get("filename", ""), urdf_dir, package_dirs)
        if path is None:
            return None
        try:
            mesh = coal.MeshLoader().load(str(path), _floats(shape.get("scale"), (1.0, 1.0, 1.0)))
        except (ValueError, RuntimeError):  # assimp: unreadable, empty or an unknown format
            return None
        return mesh if mesh.num_vertices > 0 else None
    return None


def _shape_points(geom: ET.Element, urdf_dir: Path, package_dirs: Sequence[str | os.PathLike]) -> np.ndarray | None:
    """Corners (8, 3) of coal's local bounding box of one ``<geometry>`` in its own frame [m], None if unknown."""
    for shape in geom:
        if _local(shape.tag) not in _SHAPES:
            continue
        g = _coal_shape(shape, urdf_dir, package_dirs)
        if g is None:
            return None
        g.computeLocalAABB()
        return _box_corners(np.asarray(g.aabb_local.min_, dtype=float), np.asarray(g.aabb_local.max_, dtype=float))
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

    Steps: the chain (:func:`_chain`), the joints to lock (:func:`_locks`), the XML Pinocchio reads
    (:func:`_pinocchio_xml`), the reduced model (:func:`_reduced_model`), the drive gains, transmissions and friction
    (:func:`_drives`), limits (:func:`_limits`) and geometry boxes (:func:`_body_boxes`).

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
    roots, base, in_base, dropped, on_path = _chain(path, links, joints, base_link, tip_link, remove_bodies)
    locks, reasons = _locks(path, joints, lock_joints, lock_non_revolute, in_base, dropped, on_path)
    dropped_links, continuous = _pinocchio_xml(root, joints, dropped, remove_bodies)
    model, lock_ids, locked = _reduced_model(path, root, joints, locks, dropped)
    locked_text = ", ".join(f"{nm} ({reasons.get(nm, 'locked')})" for nm, _ in locked)
    moved = {k for k in links if k not in dropped_links and k not in remove_bodies and model.existFrame(k, pin.BODY)
             and model.frames[model.getFrameId(k, pin.BODY)].parentJoint}
    _check_inertials(path, {k: links[k] for k in moved})
    if model.nv == 0:
        raise ValueError(f"{path}: URDF has no movable joint" + (f" left after locking {locked_text}" if lock_ids
                                                                 else ""))
    check_serial_revolute(model, str(path))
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
    red, rotor, damping, coul = _drives(root, arm, names, rotor_inertia)
    q_min, q_max, qd_max, tau_max = _limits(model, arm, names, continuous, notes)
    top = base if base is not None else roots[0]
    link_names = (roots[0] if len(roots) == 1 else top, *(jt.child for jt in arm))
    fixed = tuple((jt.name, jt.parent, jt.child) for jt in joints.values()
                  if jt.name not in dropped and jt.name not in names)
    boxes = _body_boxes(path, model, links, dropped_links, remove_bodies, package_dirs)
    return RobotModel(
        name=name or (model.name or path.stem), model=model, q_min=q_min, q_max=q_max, qd_max=qd_max, qdd_max=qdd,
        tau_max=tau_max, drive_gain=gain, rotor_inertia=rotor, viscous=damping, coulomb=coul,
        reduction=None if np.all(np.isnan(red)) else red, friction=_friction_attrs(arm), link_names=link_names,
        fixed_links=fixed, locked_joints=tuple(locked),
        lock_reasons=tuple((nm, reasons.get(nm, "locked")) for nm, _ in locked), notes=tuple(notes),
        body_boxes=None if np.all(np.isnan(boxes)) else boxes,
    )


def _drives(root, arm: list, names: list[str], rotor_inertia: Sequence[float] | None) -> tuple:
    """``(reduction, rotor inertia, viscous, Coulomb)`` per joint: the ``<transmission>`` reductions (NaN where
    absent) and rotor inertias (``rotor_inertia`` overrides them; 0 where absent), the ``<dynamics>`` damping and
    friction (0 where absent)."""
    n = len(names)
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
    return red, rotor, damping, coul


def _chain(path: Path, links: dict, joints: dict, base_link: str | None, tip_link: str | None,
           remove_bodies: Sequence[str]) -> tuple:
    """The arm's chain in the URDF's tree: ``(roots, base, in_base, dropped, on_path)`` -- the root links, the base
    link (None: several roots and no ``base_link``), the joints below the base, the joints (and their child links)
    beyond the tip, the joints on the path base -> tip (None without a tip). ``ValueError`` for an unknown link, no
    root link, or a tip not below the base."""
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
    return roots, base, in_base, dropped, on_path


def _locks(path: Path, joints: dict, lock_joints: Mapping[str, float] | Sequence[str] | None,
           lock_non_revolute: bool, in_base: set[str], dropped: set[str],
           on_path: set[str] | None) -> tuple[dict[str, float | None], dict[str, str]]:
    """``(locks, reasons)``: the joints to lock -> position (None: 0 clipped into the limits) and why each is locked
    (named in the notes and in joint-count errors): ``lock_joints``, off the chain, non-revolute or mimic."""
    locks: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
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
    return locks, reasons


def _pinocchio_xml(root, joints: dict, dropped: set[str], remove_bodies: Sequence[str]) -> tuple[set[str], set[str]]:
    """Edit the parsed URDF (``root``, in place) into the XML Pinocchio reads: beyond-tip links dropped, removed
    inertias dropped, continuous -> unbounded revolute. Returns ``(dropped_links, continuous joints)``."""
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
    return dropped_links, continuous


def _reduced_model(path: Path, root, joints: dict, locks: dict[str, float | None], dropped: set[str]) -> tuple:
    """Pinocchio's model of the edited XML with the ``locks`` locked: ``(model, lock_ids, locked)``, ``locked`` the
    ``(joint, position)`` of each locked joint (NaN for a joint of more than one coordinate)."""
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
    return model, lock_ids, locked


def _limits(model, arm: list, names: list[str], continuous: set[str], notes: list[str]) -> tuple:
    """``(q_min, q_max, qd_max, tau_max)`` from the model's ``<limit>`` values; continuous joints unbounded; a 0 (common
    in CAD exports) or absent velocity/effort, or lower = upper, read as unspecified (no limit), with a note
    appended to ``notes``."""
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
    return q_min, q_max, qd_max, tau_max


def _body_boxes(path: Path, model, links: dict, dropped_links: set[str], remove_bodies: Sequence[str],
                package_dirs: Sequence[str | os.PathLike]) -> np.ndarray:
    """Geometry boxes of the moving bodies, in their joint frames: ``(nv, 2, 3)`` min/max corners, NaN where a body
    has no geometry."""
    boxes = np.full((model.nv, 2, 3), np.nan)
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
    return boxes
